# Shared compile settings: agv_warnings (the warning set) and agv_options (sanitizers), both
# INTERFACE targets that every project target links PRIVATE.

add_library(agv_warnings INTERFACE)
target_compile_options(agv_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast -Woverloaded-virtual
  -Wnull-dereference -Wimplicit-fallthrough -Wsuggest-override -Wconversion)
if(AGV_WARNINGS_AS_ERRORS)
  target_compile_options(agv_warnings INTERFACE -Werror)
endif()

add_library(agv_options INTERFACE)
if(AGV_SANITIZE)
  target_compile_options(agv_options INTERFACE -fsanitize=${AGV_SANITIZE} -fno-omit-frame-pointer
                                               -fno-sanitize-recover=all)
  target_link_options(agv_options INTERFACE -fsanitize=${AGV_SANITIZE})
endif()

if(AGV_ENABLE_CCACHE)
  find_program(AGV_CCACHE ccache)
  if(AGV_CCACHE)
    set(CMAKE_CXX_COMPILER_LAUNCHER ${AGV_CCACHE} CACHE STRING "" FORCE)
  endif()
endif()

# agv_add_library(NAME SOURCES...): a static library with its own include/ root and an agv:: alias.
function(agv_add_library name)
  add_library(${name} STATIC ${ARGN})
  add_library(agv::${name} ALIAS ${name})
  target_include_directories(${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(${name} PRIVATE agv_warnings agv_options)
endfunction()
