# The README's two commands. Both create .venv on first use and install the project into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: serve test lint format bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[service,peer,test]'
	touch $(STAMP)

# make serve PORT=8100 DB=var/other.sqlite3 (defaults: the settings', AGV_PLANNER_PORT and AGV_PLANNER_DB too)
serve: $(STAMP)
	$(BIN)/agv-planner serve --host 127.0.0.1 $(if $(PORT),--port $(PORT)) $(if $(DB),--db $(DB))

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

bench: $(STAMP)
	$(BIN)/agv-planner bench core

clean:
	rm -rf $(VENV) var
