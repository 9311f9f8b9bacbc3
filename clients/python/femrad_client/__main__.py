"""python3 -m femrad_client ..."""
import sys

from .cli import main

sys.exit(main())
