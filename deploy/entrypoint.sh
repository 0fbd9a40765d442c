#!/bin/sh
# The image's entry point: serves /models/*.cas, or the bundled demo models when no archive
# is mounted there, with the browser client. Extra arguments go to `cas-server serve`.
set -eu
models=${CAS_MODELS_DIR:-/models}
demo=${CAS_DEMO_DIR:-/srv/cas/demo}
web=${CAS_WEB_DIR:-/srv/cas/web}
found=$(find "$models" -maxdepth 1 -name '*.cas' 2>/dev/null | sort)
if [ -z "$found" ]; then
  echo "no archive in $models: serving the demo models" >&2
  found=$(find "$demo" -maxdepth 1 -name '*.cas' | sort)
fi
# Archive paths hold no spaces here (file names we build or the user mounts as NAME.cas).
# shellcheck disable=SC2086
exec cas-server serve $found --tcp 0.0.0.0:7878 --http 0.0.0.0:8080 --static "$web" "$@"
