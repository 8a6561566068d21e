 * Actuator limits @MACRO@_TAU_MAX_<i> (N or N m): tau_a[i] is clipped to
 * [-@MACRO@_TAU_MAX_<i>, @MACRO@_TAU_MAX_<i>], and while an actuator saturates the weight laws hold
 * (anti-windup).
