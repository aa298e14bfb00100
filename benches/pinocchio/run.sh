#!/bin/sh
# Builds benches/pinocchio/bundle.cpp against the headers and libraries of the PyPI `pin`
# wheel (with Eigen and urdfdom's headers from PyPI `cmeel-eigen`, `cmeel-urdfdom-headers`),
# -O3, and runs it on the project's Panda URDF: one JSON line per measurement.
#   benches/pinocchio/run.sh [header-only|precompiled]...   (default: both)
# benches/pinocchio/compare.sh interleaves it with `cargo bench --bench model`.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
python3 -c "import pinocchio" 2>/dev/null || pip install --quiet pin==4.1.0
prefix=$(python3 -c "import cmeel, os; print(os.path.join(os.path.dirname(os.path.dirname(cmeel.__file__)), 'cmeel.prefix'))")
[ -f "$prefix/include/eigen3/Eigen/Core" ] || pip install --quiet cmeel-eigen==3.4.1
[ -f "$prefix/include/urdfdom_headers/urdf_model/model.h" ] || pip install --quiet cmeel-urdfdom-headers==3.0.0
# The definitions Pinocchio's CMake targets export. "header-only" instantiates the algorithms
# from the headers in this translation unit at -O3; "precompiled" takes the wheel's own
# instantiations (PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION).
defs="-DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS
  -DBOOST_FUSION_INVOKE_MAX_ARITY=12 -DPINOCCHIO_WITH_URDFDOM -DPINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3
  -DPINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0 -DPINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0"
out=${TMPDIR:-/tmp}/moca-pinocchio-bundle
variants=${*:-header-only precompiled}
for variant in $variants; do
  case $variant in
    header-only) extra="" ;;
    precompiled) extra="-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION" ;;
    *) echo "unknown variant $variant (header-only or precompiled)" >&2; exit 2 ;;
  esac
  exe="$out-$variant"
  if [ ! -x "$exe" ] || [ "$here/bundle.cpp" -nt "$exe" ] || [ "$0" -nt "$exe" ]; then
    # shellcheck disable=SC2086
    g++ -std=c++17 -O3 -DNDEBUG $defs $extra -I"$prefix/include" -I"$prefix/include/eigen3" \
        -I"$prefix/include/urdfdom_headers" "$here/bundle.cpp" -o "$exe" \
        -L"$prefix/lib" -Wl,-rpath,"$prefix/lib" -lpinocchio_parsers -lpinocchio_default -lurdfdom_model \
        -lboost_filesystem -lboost_serialization
  fi
  echo "# pinocchio $variant"
  "$exe" "$root/config/robots/panda.urdf"
done
