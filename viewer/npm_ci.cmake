# cmake -DNPM=npm -DDIR=viewer -DSTAMP=viewer/node_modules/.gestyle-lock-sha256
#       -P npm_ci.cmake
# Installs the viewer's packages with `npm ci` when node_modules is missing
# or package-lock.json differs from the one last installed (its SHA-256 is
# kept in STAMP), and otherwise leaves node_modules and STAMP untouched.
file(SHA256 "${DIR}/package-lock.json" lock_hash)
set(installed "")
if(EXISTS "${STAMP}")
  file(READ "${STAMP}" installed)
  string(STRIP "${installed}" installed)
endif()
if(installed STREQUAL lock_hash AND IS_DIRECTORY "${DIR}/node_modules/three"
   AND IS_DIRECTORY "${DIR}/node_modules/esbuild")
  return()
endif()
message(STATUS "viewer: npm ci (node_modules missing or package-lock.json changed)")
execute_process(
  COMMAND "${NPM}" ci --no-audit --no-fund --include=dev
  WORKING_DIRECTORY "${DIR}"
  RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR
    "viewer: `npm ci` failed in ${DIR} (exit ${rc}); it needs the npm "
    "registry. Configure with -DGESTYLE_VIEWER=OFF to build without the viewer.")
endif()
file(WRITE "${STAMP}" "${lock_hash}\n")
