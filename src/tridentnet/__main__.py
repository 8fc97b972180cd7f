from tridentnet.cli import main

raise SystemExit(main())
