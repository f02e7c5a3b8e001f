"""Learned safety values of the arm, with scenario-based verification.

The one that ships for ``--value learned``: a learned relaxation field of the braking
value's cylinder term (:mod:`.relaxation_field`, :mod:`.relaxation_training`), verified
as an extension of the braking set (:mod:`.braking_extension`, with the plan-then-brake
policy of :mod:`.plan_policy`).  The DeepReach-style value (``--value learned-union``):
:mod:`.kinematics` (vectorised JAX forward kinematics of the 6-DoF chain),
:mod:`.arm_hj_residual` (failure function, braking labels and the avoid HJ residual of
double-integrator joints), :mod:`.network` (SIREN-style MLP), :mod:`.training`,
:mod:`.checkpoint`, :mod:`.learned_value_function`, :mod:`.union_value_function` and
:mod:`.verification`.  See docs/learned_value.md.
"""
