# The two commands a lab needs: `make run` (the main job on a built-in default) and
# `make test`. Both set everything up first (scripts/setup.sh is idempotent and fast).
.PHONY: setup run test lint bench

setup:
	bash scripts/setup.sh

run: setup
	.venv/bin/embryo demo --out out/demo

test: setup
	bash scripts/test.sh

lint: setup
	.venv/bin/ruff check toolkit tests benchmarks experiments analysis scripts
	.venv/bin/mypy

bench: setup
	.venv/bin/python benchmarks/bench_grow.py
	.venv/bin/python benchmarks/bench_render.py
	.venv/bin/python benchmarks/bench_evolve.py
	.venv/bin/python benchmarks/bench_build.py
	.venv/bin/python benchmarks/bench_fragments.py
	.venv/bin/python benchmarks/bench_analyze.py
	.venv/bin/python benchmarks/bench_frames.py
