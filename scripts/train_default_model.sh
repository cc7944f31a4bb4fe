#!/usr/bin/env bash
# Regenerates models/cmu_default.json, the model the node uses by default: trained on everything
# in ../shared/cmu (KINESPEC_CMU_DIR overrides), the primary clips and their alternates in alt/,
# with the node's default settings and the default label embedding (README, "The label
# embedding"). `kinespec evaluate DIR --cv take` measures what it is worth on unseen takes.
set -euo pipefail
cd "$(dirname "$0")/.."
K=${KINESPEC:-build/tools/kinespec}
"$K" train "${KINESPEC_CMU_DIR:-../shared/cmu}" -o models/cmu_default.json
