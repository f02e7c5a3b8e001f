"""Learned (DeepReach-style) safety value function of the arm, with scenario-based verification.

Modules: :mod:`.kinematics` (vectorised JAX forward kinematics of the 6-DoF
chain), :mod:`.arm_hj_residual` (failure function, braking labels and the avoid
HJ residual of double-integrator joints), :mod:`.network` (SIREN-style MLP),
:mod:`.training`, :mod:`.checkpoint`, :mod:`.learned_value_function` and
:mod:`.verification`.  See docs/learned_value.md.
"""
