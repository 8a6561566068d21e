 * The actuators are not limited: tau_a is not clipped.
