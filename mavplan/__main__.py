try:
    from mavplan.cli import main
except KeyboardInterrupt:  # Ctrl-C while the interpreter imports: no traceback
    import sys

    print("mavplan: interrupted", file=sys.stderr)
    raise SystemExit(130) from None

raise SystemExit(main())
