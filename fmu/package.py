"""Pack dsas-assist.fmu: modelDescription.xml and the cdylib as binaries/x86_64-linux/dsas_assist.so.

    python3 fmu/package.py LIBDIR OUT.fmu     (LIBDIR: target/debug or target/release)
"""

import sys
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    libdir, out = Path(sys.argv[1]), Path(sys.argv[2])
    so = libdir / "libdsas_assist.so"
    if not so.is_file():
        print(f"{so} not found: cargo build -p dsas-fmu", file=sys.stderr)
        return 1
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(HERE / "modelDescription.xml", "modelDescription.xml")
        z.write(so, "binaries/x86_64-linux/dsas_assist.so")
        z.write(HERE / "README.md", "documentation/README.md")
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
