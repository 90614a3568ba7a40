from training.object_mask.train import main

raise SystemExit(main())
