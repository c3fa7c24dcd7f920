# pre-commit run --all-files: the checks of `make check`, with the project's own tools (.venv from `make setup`).
repos:
  - repo: local
    hooks:
      - id: ruff
        name: ruff (lint)
        entry: .venv/bin/ruff check --force-exclude
        language: system
        types: [python]
      - id: ruff-format
        name: ruff (format)
        entry: .venv/bin/ruff format --check --force-exclude
        language: system
        types: [python]
      - id: typos
        name: typos (spelling)
        entry: .venv/bin/typos --force-exclude
        language: system
        types: [text]
      - id: mypy
        name: mypy (package)
        entry: .venv/bin/mypy
        language: system
        pass_filenames: false
        types: [python]
