#!/usr/bin/env bash
# Regenerates models/cmu_default.json, the model the node uses by default: trained on the
# primary CMU set in ../shared/cmu (KINESPEC_CMU_DIR overrides) with the node's default settings.
set -euo pipefail
cd "$(dirname "$0")/.."
K=${KINESPEC:-build/tools/kinespec}
"$K" train "${KINESPEC_CMU_DIR:-../shared/cmu}" -o models/cmu_default.json
