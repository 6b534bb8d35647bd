"""Write the shipped example scenes (zbgym/data/scenes: hopper and drum, STL in mm and TOML).

    python scripts/make_example_scenes.py [FOLDER]
"""
import sys

from zbgym.scene.examples import EXAMPLES, write_example_files

for path in write_example_files(sys.argv[1] if len(sys.argv) > 1 else EXAMPLES):
    print(path)
