"""`python -m experiments` is the `piper-jax` command."""

from experiments.cli import main

raise SystemExit(main())
