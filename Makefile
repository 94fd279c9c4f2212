# Shortcuts for the scripts in scripts/ (the README's commands work without make).
.PHONY: setup demo test bench clean
setup:
	sh scripts/setup.sh python3 .venv
demo:
	sh scripts/demo.sh
test:
	sh scripts/test.sh
bench: setup
	.venv/bin/python benchmarks/bench_pairs.py
clean:
	rm -rf .venv demo-output build *.egg-info
