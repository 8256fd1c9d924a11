# The two commands for everything are `make demo` and `make test`; both set up first.
.PHONY: setup demo test test-fast bench lock clean

setup:
	@tools/setup.sh

demo: setup
	@./grasp-eval demo

test: setup
	@tools/run-tests

# Unit tests only (no ROS processes): quick feedback while developing.
test-fast: setup
	@tools/run-tests tests/unit

bench: setup
	@./grasp-eval bench all

# Re-pin every dependency from a fresh resolve of requirements.in.
lock:
	@rm -rf .lock-venv && python3.11 -m venv .lock-venv && .lock-venv/bin/pip install -q -r requirements.in \
	  && (echo "# Exact versions of every dependency (pip freeze of a working .venv). Regenerate: make lock"; \
	      .lock-venv/bin/pip freeze --all | grep -v -E '^(pip)==') > constraints.txt && rm -rf .lock-venv

clean:
	rm -rf .venv ros2_ws/build ros2_ws/install ros2_ws/log .cache
