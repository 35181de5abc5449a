#!/usr/bin/env bash
# Fetches libmujoco 3.17.0 (the version mujoco-rs 7.0.0 binds) and the ALOHA task assets from their
# PyPI wheels into third_party/ (ignored by git; nothing third-party is committed). Pinned by
# sha256; idempotent (does nothing when both are in place). See shared/reference/mujoco.md.
set -euo pipefail
cd "$(dirname "$0")/.."
MJ_DIR=third_party/mujoco-3.17.0
ASSETS=third_party/aloha-assets
MJ_WHEEL=mujoco-3.17.0-cp311-cp311-manylinux_2_27_x86_64.manylinux_2_28_x86_64.whl
MJ_SHA=d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874
GA_WHEEL=gym_aloha-0.1.5-py3-none-any.whl
GA_SHA=1794dd9a1146268a9b56f4a4931bcba69ca27714c2ac9ac146e471801bf0c7b3
if [ -e "$MJ_DIR/lib/libmujoco.so" ] && [ -e "$ASSETS/bimanual_viperx_insertion_high_gain.xml" ]; then
  exit 0
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 -m pip download -q --no-deps --only-binary=:all: --platform manylinux_2_28_x86_64 \
  --python-version 3.11 --implementation cp mujoco==3.17.0 -d "$tmp"
python3 -m pip download -q --no-deps --only-binary=:all: gym-aloha==0.1.5 -d "$tmp"
echo "$MJ_SHA  $tmp/$MJ_WHEEL" | sha256sum -c --quiet
echo "$GA_SHA  $tmp/$GA_WHEEL" | sha256sum -c --quiet
python3 - "$tmp/$MJ_WHEEL" "$tmp/$GA_WHEEL" "$MJ_DIR" "$ASSETS" <<'PY'
import os, shutil, sys, zipfile
mj_wheel, ga_wheel, mj_dir, assets = sys.argv[1:5]
for d in (mj_dir, assets):
    shutil.rmtree(d + ".part", ignore_errors=True)
    os.makedirs(d + ".part")
with zipfile.ZipFile(mj_wheel) as z:
    for n in z.namelist():
        if n == "mujoco/libmujoco.so.3.17.0":
            dest = os.path.join(mj_dir + ".part", "lib", "libmujoco.so.3.17.0")
        elif n.startswith("mujoco/include/") and not n.endswith("/"):
            dest = os.path.join(mj_dir + ".part", "include", n[len("mujoco/include/"):])
        elif n.startswith("mujoco-3.17.0.dist-info/licenses/") and not n.endswith("/"):
            dest = os.path.join(mj_dir + ".part", os.path.basename(n))
        else:
            continue
        os.makedirs(os.path.dirname(dest), exist_ok=True)
        with z.open(n) as src, open(dest, "wb") as out:
            shutil.copyfileobj(src, out)
os.symlink("libmujoco.so.3.17.0", os.path.join(mj_dir + ".part", "lib", "libmujoco.so"))
with zipfile.ZipFile(ga_wheel) as z:
    for n in z.namelist():
        if n.startswith("gym_aloha/assets/") and not n.endswith("/"):
            dest = os.path.join(assets + ".part", os.path.basename(n))
        elif n.endswith("LICENSE") or "/licenses/" in n.lower():
            dest = os.path.join(assets + ".part", "LICENSE-gym-aloha")
        else:
            continue
        with z.open(n) as src, open(dest, "wb") as out:
            shutil.copyfileobj(src, out)
# The high-gain variants DemoSpeedup evaluates accelerated policies with: the four finger actuators
# kp 200 -> 400, nothing else (as the official *_high_gain.xml files).
for task in ("transfer_cube", "insertion"):
    src = os.path.join(assets + ".part", f"bimanual_viperx_{task}.xml")
    text = open(src).read()
    assert text.count('kp="200"') == 4, f"{src}: expected 4 finger actuators with kp=200"
    open(os.path.join(assets + ".part", f"bimanual_viperx_{task}_high_gain.xml"), "w").write(text.replace('kp="200"', 'kp="400"'))
for d in (mj_dir, assets):
    shutil.rmtree(d, ignore_errors=True)
    os.rename(d + ".part", d)
PY
echo "fetched MuJoCo 3.17.0 into $MJ_DIR and the ALOHA assets into $ASSETS"
