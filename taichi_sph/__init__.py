"""taichi_sph: weakly compressible SPH for dam-break impacts on vertical walls.

The method is that of Jancik & Hyhlik (2021). Importing the package never initialises
Taichi; only the commands (``simulate``, ``tools/benchmark.py``...) and test fixtures do.
"""
__version__ = "0.1.0"


def code_version() -> str:
    """``git describe --always --dirty`` of the taichi_sph source, else the package version.

    Written into every run file (attribute ``code_version``), so a result can be traced to the
    code that computed it."""
    import subprocess
    from pathlib import Path

    src = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(src), "describe", "--always", "--dirty"], capture_output=True,
                             text=True, timeout=10)
        if out.returncode == 0 and out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return __version__
