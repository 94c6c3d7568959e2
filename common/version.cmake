# Writes OUT with the version macros (see CMakeLists.txt); leaves it alone
# when nothing changed. --no-optional-locks: describe --dirty must not
# rewrite the git index of a tree others are working in.
set(describe "")
find_program(GIT git)
if(GIT AND EXISTS "${SOURCE_DIR}/.git")
  execute_process(
    COMMAND ${GIT} --no-optional-locks describe --always --dirty --tags
    WORKING_DIRECTORY ${SOURCE_DIR}
    OUTPUT_VARIABLE describe OUTPUT_STRIP_TRAILING_WHITESPACE
    ERROR_QUIET RESULT_VARIABLE rc)
  if(NOT rc EQUAL 0)
    set(describe "")
  endif()
endif()
set(text "#define GESTYLE_VERSION \"${VERSION}\"\n#define GESTYLE_GIT_DESCRIBE \"${describe}\"\n#define GESTYLE_BUILD_TYPE \"${BUILD_TYPE}\"\n")
set(old "")
if(EXISTS "${OUT}")
  file(READ "${OUT}" old)
endif()
if(NOT old STREQUAL text)
  file(WRITE "${OUT}" "${text}")
endif()
