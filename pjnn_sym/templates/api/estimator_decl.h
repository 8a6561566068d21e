/* Start from the encoder positions q[@MACRO@_NQ] of a rig at rest: @NAME@_ctrl_start with zero
 * velocities. Returns as @NAME@_ctrl_start. */
int @NAME@_ctrl_start_q(@NAME@_ctrl *c, const casadi_real q[]);

/* One control period from the encoder positions only: q[@MACRO@_NQ] (encoder counts times their
 * resolution: @RESOLUTION@ m or rad) at tick k -> tau_a[@MACRO@_NU]. The velocities are estimated inside
 * the controller (@NAME@_estimator_step: backward difference through a first-order low-pass
 * at @MACRO@_VELOCITY_CUTOFF_HZ; the first call after reset takes zero velocity). Return codes as
 * @NAME@_ctrl_step (E_RANGE: q, or the estimate x_hat, outside the plausibility bounds). On a
 * nonzero code the controller state and the last estimate do not move; a rejected sample
 * (E_INPUT, E_RANGE) restarts the velocity estimator, so that the next good sample is taken
 * at zero velocity as after a reset: an encoder outage of any length ends at the next good
 * sample, not in a velocity estimate built across the gap.
 * Use either ctrl_step or ctrl_step_q on one controller, not both. */
int @NAME@_ctrl_step_q(@NAME@_ctrl *c, const casadi_real q[], @NAME@_tick k, casadi_real tau_a[]);

/* The state estimate [q_hat; dq_hat] of the last successful ctrl_step_q, into x_hat[@MACRO@_NX].
 * Returns @MACRO@_OK, or @MACRO@_E_NULL for a NULL argument. */
int @NAME@_ctrl_estimate(const @NAME@_ctrl *c, casadi_real x_hat[]);
