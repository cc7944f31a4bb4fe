#!/usr/bin/env bash
# Regenerates models/cmu_default.json, the model the node uses by default (docs/labels.md, "Across
# studios, and the default model"): the seven CMU categories learnt from ../shared/cmu
# (KINESPEC_CMU_DIR overrides), its primary clips and their alternates in alt/, and from the
# second studio's walk, run and punch takes in ../shared/bandai-1 (KINESPEC_BANDAI_DIR; CC BY-NC
# 4.0, see its README), with the node's default settings, the embedding
# features,posture_mean,joint_speed,travel, copies of every clip at 0.7 and 1.43 x its tempo,
# LDA shrinkage 0.3 and 'unknown' beyond 5 x a category's spread (what carries across studios).
# `kinespec evaluate DIR --cv take` and tests/cross_studio_test.py --table measure what it is
# worth on takes and styles it did not see. KINESPEC_CMU_ONLY=1 leaves the second studio out (a
# model free of its licence).
set -euo pipefail
cd "$(dirname "$0")/.."
K=$(realpath "${KINESPEC:-build/tools/kinespec}")
CMU=$(realpath "${KINESPEC_CMU_DIR:-../shared/cmu}")
BANDAI=$(realpath "${KINESPEC_BANDAI_DIR:-../shared/bandai-1}")
OUT=$(realpath models)/cmu_default.json
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# One folder of categories holding both studios' clips (links; the manifests give CMU's rates).
set_dir="$tmp/cmu+bandai-1"
mkdir "$set_dir"
ln -s "$CMU/MANIFEST.tsv" "$CMU/ALT_MANIFEST.tsv" "$CMU/alt" "$set_dir/"
for d in "$CMU"/*/; do
  c=$(basename "$d")
  [ "$c" = alt ] && continue
  mkdir "$set_dir/$c"
  ln -s "$d"* "$set_dir/$c/"
done
if [ "${KINESPEC_CMU_ONLY:-0}" != 1 ]; then
  for c in walk run punch; do
    ln -s "$BANDAI"/data/dataset-1_"$c"_*.bvh "$set_dir/$c/"
  done
fi
cd "$tmp"
"$K" train "cmu+bandai-1" -o "$OUT" --embedding features,posture_mean,joint_speed,travel \
  --tempo 0.7,1.43 --shrinkage 0.3 --unknown-factor 5
