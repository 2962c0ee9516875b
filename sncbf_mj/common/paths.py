"""Every file path in sncbf_mj resolves from here, so nothing depends on the working directory."""
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent.parent
REPO_DIR = PACKAGE_DIR.parent
ASSETS_DIR = REPO_DIR / "assets"
VIDEOS_DIR = REPO_DIR / "videos"
RESULTS_DIR = REPO_DIR / "results"
CHECKPOINTS = REPO_DIR / "checkpoints"


def asset(name: str) -> Path:
    """Path of an MJCF file in `assets/`; raises FileNotFoundError naming the folder."""
    path = ASSETS_DIR / name
    if not path.is_file():
        raise FileNotFoundError(f"asset {name!r} not found in {ASSETS_DIR}")
    return path
