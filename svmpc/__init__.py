"""svmpc: Safety Value MPC.

Model predictive control whose terminal constraint is a Hamilton-Jacobi safety
value function, so that any task cost can be optimised without ever entering
the failure set.  Layers (each imports only those before it):
config -> systems -> safety -> control -> simulation -> studies -> cli, with
plots in :mod:`svmpc.plots`.
"""

__version__ = "0.1.0"

__all__ = ["__version__", "load_value_function"]


def load_value_function(path, scenario=None):
    """Load a saved grid safety value function (see :mod:`svmpc.safety.grid_value_function`)."""
    from svmpc.safety.grid_value_function import load_value_function as _load

    return _load(path, scenario=scenario)
