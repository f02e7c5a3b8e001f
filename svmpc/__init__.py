"""svmpc: Safety Value MPC.

Model predictive control whose terminal constraint is a Hamilton-Jacobi safety
value function, so that any task cost can be optimised without ever entering
the failure set.  Layers (each imports only those before it):
config -> systems -> safety -> control -> simulation -> studies -> cli, with
plots in :mod:`svmpc.plots`.
"""

__version__ = "0.1.0"

__all__ = ["__version__", "load_value_function"]


def load_value_function(path, scenario=None, require_converged=True):
    """Load a saved grid safety value function (``.npz``, see :mod:`svmpc.safety.value_artifact`).

    With ``scenario`` given, an artifact made for another scenario is refused.
    Returns a :class:`~svmpc.safety.grid_value_function.GridValueFunction` with
    ``value(x)``, ``value_and_gradient(x)``, ``values_and_gradients(X)`` and
    ``safe_control(x)``.
    """
    from svmpc.safety.dubins_value import load_value_function as _load

    return _load(path, scenario=scenario, require_converged=require_converged)
