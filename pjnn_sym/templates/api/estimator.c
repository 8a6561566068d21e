int @NAME@_ctrl_start_q(@NAME@_ctrl *c, const casadi_real q[]) {
  casadi_real x[@MACRO@_NX];
  int i;
  if (!q) {
    @NAME@_ctrl_reset(c);
    return @MACRO@_E_NULL;
  }
  for (i = 0; i < @MACRO@_NQ; ++i) {
    x[i] = q[i];
    x[@MACRO@_NQ + i] = 0;
  }
  return @NAME@_ctrl_start(c, x);
}

int @NAME@_ctrl_step_q(@NAME@_ctrl *c, const casadi_real q[], @NAME@_tick k, casadi_real tau_a[]) {
  const casadi_real *arg[@MACRO@_CTRL_SZ_ARG];
  casadi_real *res[@MACRO@_CTRL_SZ_RES];
  casadi_real x_hat[@MACRO@_NX];
  int i, rc = @MACRO@_OK;
  if (!c || !q || !tau_a) {
    if (tau_a) for (i = 0; i < @MACRO@_NU; ++i) tau_a[i] = 0;
    return @MACRO@_E_NULL;
  }
  rc = ready(c, k);
  if (rc != @MACRO@_OK) {
    for (i = 0; i < @MACRO@_NU; ++i) tau_a[i] = 0;
    return rc;
  }
  if (!all_finite(q, @MACRO@_NQ)) {
    rc = @MACRO@_E_INPUT;
  } else if (!in_range(q, x_min, x_max, @MACRO@_NQ)) {
    rc = @MACRO@_E_RANGE;
  } else {
    arg[0] = c->e;
    arg[1] = q;
    res[0] = c->e_next;
    res[1] = x_hat;
    if (@NAME@_estimator_step(arg, res, c->iw, c->w, 0) != 0 || !all_finite(x_hat, @MACRO@_NX)
        || !all_finite(c->e_next, @MACRO@_NE)) {
      rc = @MACRO@_E_OUTPUT;
    } else if (!in_range(x_hat, x_min, x_max, @MACRO@_NX)) {
      rc = @MACRO@_E_RANGE;
    } else {
      rc = period(c, x_hat, k);
    }
  }
  if (rc != @MACRO@_OK) {
    /* a rejected sample restarts the estimator: the next one is taken at zero velocity, as
       after a reset, instead of being differenced against the last good one */
    if (rc == @MACRO@_E_INPUT || rc == @MACRO@_E_RANGE) memset(c->e, 0, sizeof c->e);
    for (i = 0; i < @MACRO@_NU; ++i) tau_a[i] = 0;
    return rc;
  }
  memcpy(c->e, c->e_next, sizeof c->e);
  memcpy(c->x_hat, x_hat, sizeof c->x_hat);
  commit(c, k, tau_a);
  return @MACRO@_OK;
}

int @NAME@_ctrl_estimate(const @NAME@_ctrl *c, casadi_real x_hat[]) {
  if (!c || !x_hat) return @MACRO@_E_NULL;
  memcpy(x_hat, c->x_hat, sizeof c->x_hat);
  return @MACRO@_OK;
}
