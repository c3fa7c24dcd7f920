"""`python -m cfdem_collapse.coupler CASE`: the built-in coupler, in its own process (see engine)."""

from cfdem_collapse.coupler.engine import main

main()
