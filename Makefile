# The two commands a lab needs: `make run` (the main job on a built-in default) and
# `make test`. Both set everything up first (scripts/setup.sh is idempotent and fast).
.PHONY: setup run test lint bench

setup:
	bash scripts/setup.sh

run: setup
	.venv/bin/embryo grow --count 16 --seed 1 --out out/embryos

test: setup
	bash scripts/test.sh

lint: setup
	.venv/bin/ruff check toolkit tests benchmarks
	.venv/bin/mypy

bench: setup
	.venv/bin/python benchmarks/bench_grow.py
	.venv/bin/python benchmarks/bench_render.py
	.venv/bin/python benchmarks/bench_evolve.py
	.venv/bin/python benchmarks/bench_build.py
