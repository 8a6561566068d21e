$(NAME)_demo: $(NAME)_demo.o lib$(NAME).a
	$(CC) $(CFLAGS) $(LDFLAGS) -o $@ $^ $(LDLIBS)

check: $(NAME)_demo
	./$(NAME)_demo $(NAME)_demo.csv
