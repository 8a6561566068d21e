  memset(c->e, 0, sizeof c->e);
  memset(c->x_hat, 0, sizeof c->x_hat);
