"""Learned safety values (DeepReach-style) and their scenario-based verification, for any system.

:mod:`.problem` (what training needs: l, H, a state box; control-affine systems in closed
form), :mod:`.network`, :mod:`.value_model`, :mod:`.training`, :mod:`.checkpoint`,
:mod:`.learned_value_function`, :mod:`.verification` (one level search, one
VerificationRecord).  The arm: :mod:`.arm_hj_residual` (its problem and the JAX braking
value), :mod:`.lookahead_policy` and :mod:`.union_value_function` (``--value learned``).
See docs/learned_value.md.
"""
