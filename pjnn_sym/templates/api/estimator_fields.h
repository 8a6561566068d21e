  casadi_real e[@MACRO@_NE];      /* velocity estimator state (0 after reset) */
  casadi_real e_next[@MACRO@_NE];
  casadi_real x_hat[@MACRO@_NX];  /* the last estimate [q_hat; dq_hat] */
