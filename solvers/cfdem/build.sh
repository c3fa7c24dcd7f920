#!/bin/bash
# Builds CFDEMcoupling-PUBLIC's coupling library (src/lagrangian/cfdemParticle) and its solver
# cfdemSolverPiso against Debian 12's packaged OpenFOAM v1912 (package openfoam) and LIGGGHTS 3.8.0
# (liggghts, libliggghts3, libliggghts-dev). `make cfdem` installs the Debian packages and runs it.
#
#   solvers/cfdem/build.sh [PREFIX]      PREFIX: argument, else $CFDEM_PREFIX, else <checkout>/.cfdem
#
# Inputs (environment):
#   CFDEM_TARBALL   unmodified upstream tarball (default: shared/third_party/ beside the checkout)
#   CFDEM_SRC       a CFDEMcoupling-PUBLIC checkout to build instead of the tarball (e.g. a git clone)
#   CFDEM_DEBIAN_MIRROR  Debian mirror for OpenFOAM's source package (default: the one apt uses here)
#
# Debian ships OpenFOAM's libraries but neither its headers nor wmake: both come from Debian's source
# package of the installed version, fetched through a private apt source list under PREFIX/apt (nothing
# system-wide changes). The only change to CFDEM is the project's port patch beside this script.
#
# Products: PREFIX/bin/cfdemSolverPiso (RUNPATH to PREFIX/lib), PREFIX/lib/libcfdem..., PREFIX/env.sh.
# Each step is skipped when its product exists; PREFIX/.built holds the sha256 of the CFDEM source and
# of the patch, and the CFDEM part is rebuilt from a fresh extraction when either changes.
# Each step logs to PREFIX/logs/<step>.log.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
checkout=$(cd "$here/../.." && pwd)
PREFIX=${1:-${CFDEM_PREFIX:-$checkout/.cfdem}}
mkdir -p "$PREFIX"
PREFIX=$(cd "$PREFIX" && pwd)

PATCH_FILE=$here/cfdemcoupling-abedb07-openfoam-v1912.patch
# The tarball: $CFDEM_TARBALL, else shared/third_party/ beside the checkout or in /work/shared; else a clone of
# the upstream repository at the same commit (network access), built as CFDEM_SRC.
CFDEM_COMMIT=abedb0712debed5c055be5aa7262fef62fcf3a62
if [ -z "${CFDEM_TARBALL:-}" ]; then
    for candidate in "$checkout/../shared/third_party" /work/shared/third_party; do
        if [ -f "$candidate/CFDEMcoupling-PUBLIC-abedb07.tar.gz" ]; then
            CFDEM_TARBALL=$candidate/CFDEMcoupling-PUBLIC-abedb07.tar.gz
            break
        fi
    done
fi
if [ -z "${CFDEM_TARBALL:-}" ] && [ -z "${CFDEM_SRC:-}" ]; then
    clone=$PREFIX/download/CFDEMcoupling-PUBLIC
    if [ ! -d "$clone/.git" ]; then
        echo "no CFDEMcoupling tarball found: cloning the upstream repository at ${CFDEM_COMMIT:0:7}"
        git clone -q https://github.com/CFDEMproject/CFDEMcoupling-PUBLIC "$clone.tmp" &&
            git -C "$clone.tmp" checkout -q "$CFDEM_COMMIT" && mv "$clone.tmp" "$clone" ||
            { echo "build.sh: error: no tarball (set CFDEM_TARBALL or CFDEM_SRC) and the clone failed" >&2; exit 1; }
    fi
    CFDEM_SRC=$clone
fi
CFDEM_TARBALL=${CFDEM_TARBALL:-}
CFDEM_SRC=${CFDEM_SRC:-}
NPROCS=${WM_NCOMPPROCS:-2}

OF_SRC=$PREFIX/openfoam-src                   # OpenFOAM v1912 source: src/ (headers), wmake/, etc/, bin/
SRC=$PREFIX/src/CFDEMcoupling-PUBLIC          # patched CFDEM tree (objects are built inside it)
LOGS=$PREFIX/logs
STAMP=$PREFIX/.built

mkdir -p "$LOGS"
started=$SECONDS

heading() { printf '\n==> %s\n' "$*"; }
die() { printf 'build.sh: error: %s\n' "$*" >&2; exit 1; }

# step NAME FUNCTION: runs FUNCTION with errexit in a subshell, output to logs/NAME.log; on failure
# names the step and its log and shows the log's last lines.
step() {
    local name=$1 log=$LOGS/$1.log rc t0=$SECONDS
    shift
    set +e
    ( set -euo pipefail; "$@" ) >"$log" 2>&1
    rc=$?
    set -e
    if [ "$rc" != 0 ]; then
        printf '\nbuild.sh: step "%s" failed (exit %s); log: %s\n--- last lines of the log ---\n' \
            "$name" "$rc" "$log" >&2
        tail -n 25 "$log" >&2
        exit 1
    fi
    printf '    done in %ss (log: %s)\n' "$((SECONDS - t0))" "$log"
}

# ---------------------------------------------------------------------------------------------------
# What the build needs from Debian (make cfdem installs it).
need_pkgs=(openfoam libopenfoam liggghts libliggghts3 libliggghts-dev libopenmpi-dev)
for p in "${need_pkgs[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' ||
        die "Debian package $p is not installed (make cfdem installs: ${need_pkgs[*]})"
done
for c in apt-get tar bzip2 patch g++ make mpicc sha256sum; do
    command -v "$c" >/dev/null || die "command $c not found (make cfdem installs what the build needs)"
done

# Where Debian put OpenFOAM's libraries and LIGGGHTS' library and headers.
FOAM_LIBBIN=$(dirname "$(dpkg -L libopenfoam | grep -m1 '/libfiniteVolume\.so$')")
LIGGGHTS_SO=$(dpkg -L libliggghts3 | grep -m1 -E '/libliggghts\.so\.[0-9]+$')
LIGGGHTS_INC=$(dirname "$(dpkg -L libliggghts-dev | grep -m1 '/lammps\.h$')")
OF_SRC_VERSION=$(dpkg-query -W -f='${source:Version}' openfoam)     # e.g. 1912.200626-1
[ -f "$FOAM_LIBBIN/libOpenFOAM.so" ] || die "libOpenFOAM.so not found in $FOAM_LIBBIN"
[ -f "$LIGGGHTS_INC/library_cfd_coupling.h" ] || die "LIGGGHTS coupling header not in $LIGGGHTS_INC"

# CFDEM source and its checksum (tarball, or the files of a user's tree that the build uses).
cfdem_parts=(src/lagrangian/cfdemParticle applications/solvers/cfdemSolverPiso)
if [ -n "$CFDEM_SRC" ]; then
    CFDEM_SRC=$(cd "$CFDEM_SRC" && pwd) || die "CFDEM_SRC=$CFDEM_SRC is not a directory"
    for d in "${cfdem_parts[@]}"; do [ -d "$CFDEM_SRC/$d" ] || die "CFDEM_SRC has no $d"; done
    src_label="directory $CFDEM_SRC"
    src_sha=$(cd "$CFDEM_SRC" && find "${cfdem_parts[@]}" -type f ! -path '*/lnInclude/*' \
        ! -path '*/Make/linux64*' -print0 | LC_ALL=C sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)
else
    [ -f "$CFDEM_TARBALL" ] || die "CFDEM tarball not found: $CFDEM_TARBALL (set CFDEM_TARBALL or CFDEM_SRC)"
    CFDEM_TARBALL=$(cd "$(dirname "$CFDEM_TARBALL")" && pwd)/$(basename "$CFDEM_TARBALL")
    src_label="tarball $CFDEM_TARBALL"
    src_sha=$(sha256sum "$CFDEM_TARBALL" | cut -d' ' -f1)
fi
[ -f "$PATCH_FILE" ] || die "port patch not found: $PATCH_FILE"
patch_sha=$(sha256sum "$PATCH_FILE" | cut -d' ' -f1)
want_stamp="cfdem-source-sha256 $src_sha
patch-sha256 $patch_sha"

# ---------------------------------------------------------------------------------------------------
# The OpenFOAM environment wmake needs, set explicitly (Debian's build: linux64Gcc, DP, Int32, Opt,
# system Open MPI); WM_PROJECT_DIR is the extracted source, the libraries are Debian's.
openfoam_build_env() {
    export WM_PROJECT=OpenFOAM WM_PROJECT_VERSION=v1912
    export WM_PROJECT_DIR=$OF_SRC WM_DIR=$OF_SRC/wmake
    export WM_ARCH=linux64 WM_COMPILER=Gcc WM_COMPILER_TYPE=system WM_COMPILER_LIB_ARCH=64
    export WM_PRECISION_OPTION=DP WM_LABEL_SIZE=32 WM_LABEL_OPTION=Int32 WM_COMPILE_OPTION=Opt
    export WM_OPTIONS=linux64GccDPInt32Opt WM_OSTYPE=POSIX
    export WM_MPLIB=SYSTEMOPENMPI FOAM_MPI=openmpi-system
    MPI_ARCH_PATH=$(dirname "$(mpicc --showme:incdirs | tr ' ' '\n' | grep -m1 .)")
    export MPI_ARCH_PATH
    export WM_NCOMPPROCS=$NPROCS
    export FOAM_SRC=$OF_SRC/src LIB_SRC=$OF_SRC/src FOAM_ETC=$OF_SRC/etc
    export FOAM_LIBBIN=$FOAM_LIBBIN FOAM_USER_LIBBIN=$PREFIX/lib
    export FOAM_APPBIN=/usr/bin FOAM_USER_APPBIN=$PREFIX/bin
    export PATH=$WM_DIR:$OF_SRC/bin:$PATH
    unset FOAM_EXTRA_CXXFLAGS MAKEFLAGS
}

# The variables CFDEM's etc/bashrc would set, for this prefix (CFDEM_WM_PROJECT_VERSION=60: the
# OpenFOAM-6 code paths, constrainPressure and additionalLibs_6, are the ones that work on v1912).
cfdem_build_env() {
    export CFDEM_VERSION=PUBLIC CFDEM_PROJECT_DIR=$SRC
    export CFDEM_SRC_DIR=$SRC/src CFDEM_SOLVER_DIR=$SRC/applications/solvers
    export CFDEM_LIB_DIR=$PREFIX/lib CFDEM_APP_DIR=$PREFIX/bin
    export CFDEM_LIB_NAME=lagrangianCFDEM-PUBLIC-$WM_PROJECT_VERSION
    export CFDEM_ADD_LIBS_DIR=$SRC/src/lagrangian/cfdemParticle/etc/addLibs_universal
    export CFDEM_ADD_LIBS_NAME=additionalLibs_6
    export CFDEM_WM_PROJECT_VERSION=60
    # LIGGGHTS: Debian's headers; Make/options links PREFIX/lib/liblmp_auto.so to
    # CFDEM_LIGGGHTS_LIB_PATH/liblmp_auto.so, a link to Debian's libliggghts.so.N (its SONAME is what
    # the library records, so nothing of LIGGGHTS is needed from PREFIX at run time).
    export CFDEM_LIGGGHTS_SRC_DIR=$LIGGGHTS_INC CFDEM_LIGGGHTS_MAKEFILE_NAME=auto
    export CFDEM_LIGGGHTS_LIB_NAME=lmp_auto CFDEM_LIGGGHTS_LIB_PATH=$PREFIX/liggghts
    unset CFDEM_LIGGGHTS_MAKEFILE_POSTFIX
    # Make/options asks `git describe` for a version: keep it from describing an enclosing checkout.
    export GIT_CEILING_DIRECTORIES=$PREFIX
}

# ---------------------------------------------------------------------------------------------------
# (a) OpenFOAM source package, through a private apt source list.
fetch_openfoam_source() {
    local apt=$PREFIX/apt codename mirror signed="" dl orig
    codename=$(. /etc/os-release && echo "${VERSION_CODENAME:-}")
    [ -n "$codename" ] || { echo "no VERSION_CODENAME in /etc/os-release"; return 1; }
    mirror=${CFDEM_DEBIAN_MIRROR:-}
    if [ -z "$mirror" ]; then   # the mirror this machine's apt uses for the release (deb822 or one-line)
        mirror=$(shopt -s nullglob; awk -v s="$codename" 'BEGIN { RS = ""; FS = "\n" }
            { u = ""; ok = 0
              for (i = 1; i <= NF; i++) {
                  if ($i ~ /^URIs:/) { split($i, a, " "); u = a[2] }
                  if ($i ~ /^Suites:/) { n = split($i, b, " "); for (j = 2; j <= n; j++) if (b[j] == s) ok = 1 }
              }
              if (ok && u != "") { print u; exit } }' /etc/apt/sources.list.d/*.sources /dev/null)
    fi
    if [ -z "$mirror" ]; then
        mirror=$(shopt -s nullglob; awk -v s="$codename" '$1 == "deb" { i = 2
                if ($2 ~ /^\[/) { while (i <= NF && $i !~ /\]$/) i++; i++ }
                if ($(i + 1) == s) { print $i; exit } }' /etc/apt/sources.list /etc/apt/sources.list.d/*.list /dev/null)
    fi
    mirror=${mirror:-http://deb.debian.org/debian}
    [ -f /usr/share/keyrings/debian-archive-keyring.gpg ] &&
        signed="[signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] "
    echo "source package openfoam=$OF_SRC_VERSION from $mirror $codename"

    mkdir -p "$apt/lists/partial" "$apt/cache/archives/partial" "$apt/sources.list.d"
    echo "deb-src $signed$mirror $codename main" >"$apt/sources.list"
    local opts=(-o "Dir::Etc::SourceList=$apt/sources.list" -o "Dir::Etc::SourceParts=$apt/sources.list.d"
        -o "Dir::State::Lists=$apt/lists" -o "Dir::Cache=$apt/cache")
    [ "$(id -u)" = 0 ] && opts+=(-o APT::Sandbox::User=root)   # our private dirs are root's

    dl=$apt/download
    if ! compgen -G "$dl/openfoam_*.orig.tar.*" >/dev/null; then
        apt-get "${opts[@]}" update
        rm -rf "$dl.tmp" && mkdir -p "$dl.tmp"
        (cd "$dl.tmp" && apt-get "${opts[@]}" source --download-only "openfoam=$OF_SRC_VERSION")
        rm -rf "$dl" && mv "$dl.tmp" "$dl"
    fi
    orig=$(compgen -G "$dl/openfoam_*.orig.tar.*" | head -n1)
    echo "extracting src, wmake, etc, bin from $orig"
    rm -rf "$OF_SRC.tmp" && mkdir -p "$OF_SRC.tmp"
    tar -xf "$orig" -C "$OF_SRC.tmp" --strip-components=1 \
        --wildcards --no-wildcards-match-slash '*/src' '*/wmake' '*/etc' '*/bin' '*/META-INFO'
    if [ ! -f "$OF_SRC.tmp/src/OpenFOAM/include/foamVersion.H" ] || [ ! -x "$OF_SRC.tmp/wmake/wmake" ]; then
        echo "$orig has no src/OpenFOAM/include/foamVersion.H or wmake/wmake"; return 1
    fi
    echo "$OF_SRC_VERSION" >"$OF_SRC.tmp/.source-version"
    rm -rf "$OF_SRC" && mv "$OF_SRC.tmp" "$OF_SRC"
}

# (b) wmake's tools and the lnInclude directories of OpenFOAM's src/.
build_wmake() {
    openfoam_build_env
    "$WM_DIR/src/Allmake"
    # wmake links with -L$WM_PROJECT_DIR/platforms/$WM_OPTIONS/lib: there, Debian's libraries
    mkdir -p "$OF_SRC/platforms/$WM_OPTIONS"
    ln -sfn "$FOAM_LIBBIN" "$OF_SRC/platforms/$WM_OPTIONS/lib"
    (cd "$OF_SRC/src" && wmakeLnIncludeAll -j"$NPROCS" .)
    touch "$OF_SRC/.wmake-ready"
}

# (c) CFDEM source: extract (or copy) and patch.
prepare_cfdem_source() {
    rm -rf "$SRC.tmp" && mkdir -p "$SRC.tmp"
    if [ -n "$CFDEM_SRC" ]; then
        local parts=("${cfdem_parts[@]}")
        [ -d "$CFDEM_SRC/tutorials/cfdemSolverPiso" ] && parts+=(tutorials/cfdemSolverPiso)
        echo "copying ${parts[*]} from $CFDEM_SRC"
        tar -C "$CFDEM_SRC" --exclude=.git --exclude=lnInclude --exclude='Make/linux64*' \
            -cf - "${parts[@]}" | tar -C "$SRC.tmp" -xf -
    else
        echo "extracting $CFDEM_TARBALL"
        tar -xzf "$CFDEM_TARBALL" -C "$SRC.tmp" --strip-components=1
    fi
    echo "applying $PATCH_FILE"
    patch -d "$SRC.tmp" -p1 --forward --no-backup-if-mismatch <"$PATCH_FILE"
    echo "$want_stamp" >"$SRC.tmp/.port"
    rm -rf "$SRC" && mkdir -p "$(dirname "$SRC")" && mv "$SRC.tmp" "$SRC"
}

# (d) the coupling library, then the solver (RUNPATH to PREFIX/lib through CFDEM's own hook).
build_cfdem() {
    openfoam_build_env
    cfdem_build_env
    mkdir -p "$PREFIX/lib" "$PREFIX/bin" "$CFDEM_LIGGGHTS_LIB_PATH"
    ln -sfn "$LIGGGHTS_SO" "$CFDEM_LIGGGHTS_LIB_PATH/liblmp_auto.so"
    echo "== library lib$CFDEM_LIB_NAME.so"
    (cd "$CFDEM_SRC_DIR/lagrangian/cfdemParticle" && wmake -j"$NPROCS" libso)
    [ -f "$CFDEM_LIB_DIR/lib$CFDEM_LIB_NAME.so" ]
    echo "== solver cfdemSolverPiso"
    (cd "$CFDEM_SOLVER_DIR/cfdemSolverPiso" && OPTIONS_EXTRA_RPATH="-Wl,-rpath,$PREFIX/lib" wmake -j"$NPROCS")
    [ -x "$CFDEM_APP_DIR/cfdemSolverPiso" ]
    echo "== linkage"
    readelf -d "$CFDEM_APP_DIR/cfdemSolverPiso" | grep -E 'RPATH|RUNPATH'
    if ldd "$CFDEM_APP_DIR/cfdemSolverPiso" | grep 'not found'; then return 1; fi
}

# (e) the run-time environment.
write_env() {
    cat >"$PREFIX/env.sh.tmp" <<EOF
# Run-time environment of cfdemSolverPiso built by solvers/cfdem/build.sh: source it.
# The solver finds its library through its RUNPATH; LD_LIBRARY_PATH is only a fallback.
export CFDEM_PREFIX=$PREFIX
case ":\$PATH:" in *":$PREFIX/bin:"*) ;; *) export PATH=$PREFIX/bin:\$PATH ;; esac
case ":\${LD_LIBRARY_PATH:-}:" in *":$PREFIX/lib:"*) ;;
    *) export LD_LIBRARY_PATH=$PREFIX/lib\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH} ;; esac
# Debian's OpenFOAM v1912 at run time: etc/controlDict of the package (not the source tree above)
export WM_PROJECT_DIR=/usr/share/openfoam
# the DEM-only runs of a case (initial packing) use Debian's LIGGGHTS executable
export CFDEM_LIGGGHTS_EXEC=\${CFDEM_LIGGGHTS_EXEC:-$(command -v liggghts || echo liggghts)}
EOF
    mv "$PREFIX/env.sh.tmp" "$PREFIX/env.sh"
}

# ---------------------------------------------------------------------------------------------------
echo "CFDEMcoupling-PUBLIC for OpenFOAM v1912 + LIGGGHTS 3.8.0 -> $PREFIX"

heading "1/6 OpenFOAM v1912 source (headers + wmake) -> $OF_SRC"
if [ -f "$OF_SRC/.source-version" ] && [ "$(cat "$OF_SRC/.source-version")" = "$OF_SRC_VERSION" ]; then
    echo "    present (openfoam source $OF_SRC_VERSION)"
else
    rm -f "$OF_SRC/.wmake-ready"
    step openfoam-source fetch_openfoam_source
fi

heading "2/6 wmake tools and lnInclude"
if [ -f "$OF_SRC/.wmake-ready" ] && [ -x "$OF_SRC/platforms/tools/linux64Gcc/wmkdepend" ]; then
    echo "    present"
else
    step wmake build_wmake
fi

built=false
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want_stamp" ] && [ -x "$PREFIX/bin/cfdemSolverPiso" ]; then
    built=true
else
    rm -f "$STAMP"      # written again last: its presence means a finished build
fi

heading "3/6 CFDEM source ($src_label) + port patch -> $SRC"
if $built || { [ -f "$SRC/.port" ] && [ "$(cat "$SRC/.port")" = "$want_stamp" ]; }; then
    echo "    present (source and patch unchanged)"
else
    rm -f "$STAMP" "$PREFIX/bin/cfdemSolverPiso" "$PREFIX"/lib/liblagrangianCFDEM-*.so
    step cfdem-source prepare_cfdem_source
fi

heading "4/6 library and cfdemSolverPiso (wmake -j$NPROCS)"
if $built; then
    echo "    present (built from this source and patch)"
else
    step cfdem-build build_cfdem
fi

heading "5/6 run-time environment -> $PREFIX/env.sh"
step env write_env

heading "6/6 stamp -> $STAMP"
echo "$want_stamp" >"$STAMP"
sed 's/^/    /' "$STAMP"

printf '\nbuild.sh: finished in %ss\n' "$((SECONDS - started))"
echo "cfdemSolverPiso: $PREFIX/bin/cfdemSolverPiso  (environment: . $PREFIX/env.sh)"
