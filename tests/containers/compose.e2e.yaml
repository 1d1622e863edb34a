# tests/containers/e2e.sh's overlay on deploy/compose.yaml: each simulator names its Theorem 1 problem by a
# gain set (`--gain-set`: the client then asks the server for that problem's gain set and ignores the
# file's gains), so that two designs are in play: design A (sim1-sim4) and design B (sim5-sim8), each with
# one tau_1 candidate, which solves in about half the time of the default design's three. The script
# writes the two files into the output directory (DSAS_OUT, /out here) before the simulators start.
services:
  sim1:
    command: run paper --server http://server:50051 --out /out/sim1 --quiet --gain-set /out/gain-set-a.json ${DSAS_RUN_ARGS:-}
  sim2:
    command: run paper --server http://server:50051 --out /out/sim2 --quiet --gain-set /out/gain-set-a.json ${DSAS_RUN_ARGS:-}
  sim3:
    command: run paper --server http://server:50051 --out /out/sim3 --quiet --gain-set /out/gain-set-a.json ${DSAS_RUN_ARGS:-}
  sim4:
    command: run paper --server http://server:50051 --out /out/sim4 --quiet --gain-set /out/gain-set-a.json ${DSAS_RUN_ARGS:-}
  sim5:
    command: run paper --server http://server:50051 --out /out/sim5 --quiet --gain-set /out/gain-set-b.json ${DSAS_RUN_ARGS:-}
  sim6:
    command: run paper --server http://server:50051 --out /out/sim6 --quiet --gain-set /out/gain-set-b.json ${DSAS_RUN_ARGS:-}
  sim7:
    command: run paper --server http://server:50051 --out /out/sim7 --quiet --gain-set /out/gain-set-b.json ${DSAS_RUN_ARGS:-}
  sim8:
    command: run paper --server http://server:50051 --out /out/sim8 --quiet --gain-set /out/gain-set-b.json ${DSAS_RUN_ARGS:-}
