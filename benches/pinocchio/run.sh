#!/bin/sh
# Builds benches/pinocchio/bundle.cpp against the headers and libraries of the PyPI `pin`
# wheel (with Eigen and urdfdom's headers from PyPI `cmeel-eigen`, `cmeel-urdfdom-headers`),
# -O3, and runs it on the project's Panda URDF.
# Run it in the same sitting as `cargo bench --bench model` and compare the figures.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
python3 -c "import pinocchio" 2>/dev/null || pip install --quiet pin==4.1.0
prefix=$(python3 -c "import cmeel, os; print(os.path.join(os.path.dirname(os.path.dirname(cmeel.__file__)), 'cmeel.prefix'))")
[ -f "$prefix/include/eigen3/Eigen/Core" ] || pip install --quiet cmeel-eigen==3.4.1
[ -f "$prefix/include/urdfdom_headers/urdf_model/model.h" ] || pip install --quiet cmeel-urdfdom-headers==3.0.0
# The definitions Pinocchio's CMake targets export; the algorithms are instantiated from the
# headers in this translation unit, at -O3 (the header-only build), and, as a second figure,
# taken from the wheel's precompiled instantiations (PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION).
defs="-DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS
  -DBOOST_FUSION_INVOKE_MAX_ARITY=12 -DPINOCCHIO_WITH_URDFDOM -DPINOCCHIO_URDFDOM_HEADERS_MAJOR_VERSION=3
  -DPINOCCHIO_URDFDOM_HEADERS_MINOR_VERSION=0 -DPINOCCHIO_URDFDOM_HEADERS_PATCH_VERSION=0"
out=${TMPDIR:-/tmp}/moca-pinocchio-bundle
for variant in header-only precompiled; do
  extra=""
  [ "$variant" = precompiled ] && extra="-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION"
  # shellcheck disable=SC2086
  g++ -std=c++17 -O3 -DNDEBUG $defs $extra -I"$prefix/include" -I"$prefix/include/eigen3" \
      -I"$prefix/include/urdfdom_headers" "$here/bundle.cpp" -o "$out-$variant" \
      -L"$prefix/lib" -Wl,-rpath,"$prefix/lib" -lpinocchio_parsers -lpinocchio_default -lurdfdom_model \
      -lboost_filesystem -lboost_serialization
  echo "# pinocchio $variant"
  "$out-$variant" "$root/config/robots/panda.urdf"
done
