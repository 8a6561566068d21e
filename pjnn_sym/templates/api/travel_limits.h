 * Travel limits @MACRO@_Q_MIN_<j>, @MACRO@_Q_MAX_<j> (m or rad, joint j): the plan stays within them;
 * the controller does not enforce them (a safety layer should).
