# The browser viewer (`gestyle view`): three.js bundled by esbuild into one
# self-contained page, ${CMAKE_BINARY_DIR}/viewer/gestyle-viewer.html. Built
# with the default target when Node.js and npm are installed; without them
# the C++ build goes on and `gestyle view` says what is missing.
option(GESTYLE_VIEWER "Build the browser viewer when Node.js and npm are found" ON)
if(NOT GESTYLE_VIEWER)
  return()
endif()
find_program(GESTYLE_NPM npm)
find_program(GESTYLE_NODE node)
if(NOT GESTYLE_NPM OR NOT GESTYLE_NODE)
  message(STATUS "viewer: Node.js/npm not found; `gestyle view` will lack "
                 "its page (apt-get install nodejs npm, then re-run cmake)")
  return()
endif()

set(GESTYLE_VIEWER_OUT_DIR "${CMAKE_BINARY_DIR}/viewer")
set(viewer_page "${GESTYLE_VIEWER_OUT_DIR}/gestyle-viewer.html")
# Written by npm_ci.cmake only when it (re)installs node_modules, so the
# bundle is rebuilt exactly when the packages changed.
set(viewer_installed "${CMAKE_CURRENT_SOURCE_DIR}/node_modules/.gestyle-lock-sha256")

# Runs at every build but only calls `npm ci` when node_modules is missing
# or package-lock.json changed since the last install.
add_custom_target(gestyle_viewer_packages
  COMMAND ${CMAKE_COMMAND} -DNPM=${GESTYLE_NPM}
          -DDIR=${CMAKE_CURRENT_SOURCE_DIR} -DSTAMP=${viewer_installed}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/npm_ci.cmake
  BYPRODUCTS ${viewer_installed}
  COMMENT "viewer: checking node_modules against package-lock.json"
  VERBATIM)

file(GLOB viewer_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/src/*")
add_custom_command(
  OUTPUT ${viewer_page}
  COMMAND ${GESTYLE_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/build.mjs ${GESTYLE_VIEWER_OUT_DIR}
  DEPENDS ${viewer_sources} ${CMAKE_CURRENT_SOURCE_DIR}/build.mjs
          ${viewer_installed} gestyle_viewer_packages
  WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
  COMMENT "viewer: bundling gestyle-viewer.html"
  VERBATIM)
add_custom_target(gestyle_viewer ALL DEPENDS ${viewer_page})

install(FILES ${viewer_page} DESTINATION share/gestyle/viewer)
