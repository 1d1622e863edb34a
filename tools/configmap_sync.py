"""Check that a Kubernetes ConfigMap carries a file of the repository verbatim.

    configmap_sync.py MANIFEST CONFIGMAP KEY FILE

Exit 0 when the ConfigMap CONFIGMAP in the multi-document MANIFEST has FILE's exact text under data.KEY;
1 otherwise, with a unified diff. (deploy/k8s/dsas-proxy.yaml embeds deploy/haproxy/haproxy.cfg, so that
`kubectl apply -f deploy/k8s/` needs nothing else.)
"""

import difflib
import sys

import yaml


def main(manifest: str, name: str, key: str, path: str) -> int:
    with open(manifest, encoding="utf-8") as f:
        docs = [d for d in yaml.safe_load_all(f) if d]
    maps = [d for d in docs if d.get("kind") == "ConfigMap" and d["metadata"]["name"] == name]
    if len(maps) != 1:
        print(f"{manifest}: {len(maps)} ConfigMaps named {name}, expected 1", file=sys.stderr)
        return 1
    have = maps[0].get("data", {}).get(key)
    with open(path, encoding="utf-8") as f:
        want = f.read()
    if have == want:
        return 0
    diff = difflib.unified_diff(
        want.splitlines(True),
        (have or "").splitlines(True),
        fromfile=path,
        tofile=f"{manifest}: ConfigMap {name}, {key}",
    )
    sys.stderr.writelines(diff)
    print(f"\n{manifest}: ConfigMap {name} differs from {path}: copy the file into it", file=sys.stderr)
    return 1


if __name__ == "__main__":
    if len(sys.argv) != 5:
        sys.exit(__doc__)
    sys.exit(main(*sys.argv[1:]))
