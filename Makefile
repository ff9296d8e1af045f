# The commands the README names. Every target sets itself up first and is quick when already set up.
PY      := .venv/bin/python
PIP     := .venv/bin/pip
STAMP   := .venv/.installed
DEB_LIBS := libusb-1.0-0 libgomp1

.PHONY: setup test demo bench retrain-model clean-venv up down

setup: $(STAMP)

# Re-install when the project's dependencies change; Debian's libraries that Open3D needs are
# installed only where missing (they need root, which the CI machine has).
$(STAMP): pyproject.toml
	@missing=""; for p in $(DEB_LIBS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then echo "installing Debian packages:$$missing"; \
	  (apt-get install -y -q $$missing || (apt-get update -q && apt-get install -y -q $$missing)) >/dev/null; fi
	@test -x $(PY) || python3 -m venv .venv
	$(PIP) install -q -e '.[test]'
	@touch $(STAMP)

test: setup
	$(PY) -m pytest

demo: setup
	bash samples/demo.sh

# The whole service on this machine, without Docker (Redis, S3 server, workers, beat, API).
up: setup
	$(PY) scripts/local_stack.py up

down:
	@test -x $(PY) && $(PY) scripts/local_stack.py down || true

bench: setup
	$(PY) -m bench.run_all

# The shipped model, from nothing (about 6 h on 2 cores; resumable): docs/MODEL_CARD.md
retrain-model: setup
	bash scripts/retrain_default_model.sh

clean-venv:
	rm -rf .venv
