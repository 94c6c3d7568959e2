# gestyle-train: the libtorch trainer (built only when Torch is found).
# Torch's compile options and include paths reach only these targets; its
# imported headers are SYSTEM, so -Werror applies to our code alone.
add_library(gestyle_train_lib STATIC
  data.cc
  export.cc
  loop.cc
  losses.cc
  mirror.cc
  modules.cc
  options.cc
  recipes.cc
  trainer.cc
)
target_include_directories(gestyle_train_lib PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(gestyle_train_lib PUBLIC gestyle_core gestyle_eval gestyle_options gestyle_progress torch)

add_executable(gestyle-train main.cc)
target_link_libraries(gestyle-train PRIVATE gestyle_train_lib)
