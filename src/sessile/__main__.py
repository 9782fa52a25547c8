import sys

try:
    from sessile.cli import main
except KeyboardInterrupt:  # Ctrl-C while the modules import: one line, no traceback
    sys.stderr.write("sessile: interrupted\n")
    sys.exit(130)

main()
