import sys

from components.fmi.build import default_fmu_dir, main

if sys.argv[1:2] == ["check"]:
    from fmucheck import main as check

    sys.exit(check(sys.argv[2:], fmu_dir=default_fmu_dir()))
sys.exit(main())
