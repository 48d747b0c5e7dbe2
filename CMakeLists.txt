# The compiled closed-chain core (issue 17): coopctl/model/_core, a nanobind module
# against the Pinocchio C++ library the `pin` wheel ships (libpinocchio), built by
# scikit-build-core from pyproject.toml.  Without a C++ compiler the configure step
# stops with a message naming what is missing and the two ways on (install one, or
# -C cmake.define.COOPCTL_CORE=OFF for the Python backend alone).
cmake_minimum_required(VERSION 3.18...3.31)
project(coopctl_core LANGUAGES NONE)

# -C cmake.define.COOPCTL_CORE=OFF installs coopctl without the core.  Read once, not
# kept in the cache of the reused build folder: the next plain install builds it again.
if(DEFINED COOPCTL_CORE AND NOT COOPCTL_CORE)
  set(_coopctl_core OFF)
else()
  set(_coopctl_core ON)
endif()
unset(COOPCTL_CORE CACHE)
if(NOT _coopctl_core)
  message(STATUS "coopctl: COOPCTL_CORE=OFF: the compiled core is not built; coopctl "
          "runs on its Python backend (backend: python)")
  # The mark coopctl.model.compiled looks for: the core was left out on purpose.
  file(WRITE "${CMAKE_BINARY_DIR}/_core_disabled.py"
       "\"\"\"coopctl was installed with -C cmake.define.COOPCTL_CORE=OFF.\"\"\"\n")
  install(FILES "${CMAKE_BINARY_DIR}/_core_disabled.py" DESTINATION coopctl/model)
  return()
endif()

include(CheckLanguage)
# A compiler not found by an earlier install (cached in the reused build folder) is
# looked for again: the message below says to install one and run the install again.
if(NOT CMAKE_CXX_COMPILER)
  unset(CMAKE_CXX_COMPILER CACHE)
endif()
check_language(CXX)
if(NOT CMAKE_CXX_COMPILER)
  message(FATAL_ERROR
    "coopctl: no C++ compiler found (CMake looked for one through the CXX variable and "
    "on PATH), so the compiled core coopctl.model._core cannot be built. Either install a "
    "C++17 compiler (Debian/Ubuntu: apt install g++; Fedora: dnf install gcc-c++) and run "
    "the install again, or install without the core, on the Python backend (slower, "
    "the same numbers): pip install -c constraints.txt -e . -C cmake.define.COOPCTL_CORE=OFF")
endif()
enable_language(CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)

# The cmeel prefix of the build environment: libpinocchio's headers, library and
# CMake files, cmeel-eigen's Eigen and cmeel-urdfdom-headers, installed there by the
# build requirements of pyproject.toml.
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
          "import cmeel, pathlib; print(pathlib.Path(cmeel.__file__).parents[1] / 'cmeel.prefix')"
  OUTPUT_VARIABLE COOPCTL_CMEEL_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE _cmeel_rc)
if(NOT _cmeel_rc EQUAL 0 OR NOT EXISTS "${COOPCTL_CMEEL_PREFIX}")
  message(FATAL_ERROR "coopctl: the build environment has no cmeel prefix "
          "(pyproject.toml's build requirements libpinocchio and cmeel-eigen bring it)")
endif()
list(PREPEND CMAKE_PREFIX_PATH "${COOPCTL_CMEEL_PREFIX}")

execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE nanobind_ROOT OUTPUT_STRIP_TRAILING_WHITESPACE)
find_package(nanobind CONFIG REQUIRED)
find_package(pinocchio REQUIRED)

# NOMINSIZE: nanobind compiles a module at -Os by default (after the build type's
# -O3), which made Pinocchio's inlined algorithms (crba) and Eigen's small products
# 2 to 10 times slower (docs/compiled-core.md).
nanobind_add_module(_core NB_STATIC NOMINSIZE src/core/module.cpp src/core/chain.cpp
  src/core/flexible.cpp src/core/step.cpp src/core/estimate.cpp
  src/core/distribution.cpp src/core/qp.cpp src/core/rigid_tick.cpp
  src/core/observer.cpp)
target_link_libraries(_core PRIVATE pinocchio::pinocchio_default)
# ProxSuite's dense ProxQP (src/core/qp.cpp) is header-only: its headers come from the
# `proxsuite` wheel of the build requirements, in the same cmeel prefix.
find_path(COOPCTL_PROXSUITE_INCLUDE proxsuite/proxqp/dense/dense.hpp
  PATHS "${COOPCTL_CMEEL_PREFIX}/include" NO_DEFAULT_PATH)
if(NOT COOPCTL_PROXSUITE_INCLUDE)
  message(FATAL_ERROR "coopctl: ProxSuite's headers are not in the build environment's "
          "cmeel prefix (pyproject.toml's build requirement proxsuite brings them)")
endif()
target_include_directories(_core PRIVATE "${COOPCTL_PROXSUITE_INCLUDE}")
target_compile_definitions(_core PRIVATE
  COOPCTL_PINOCCHIO_VERSION="${pinocchio_VERSION}")
# At run time libpinocchio_default.so is the runtime `pin` wheel's, in
# site-packages/cmeel.prefix/lib, two folders above coopctl/model/.
set_target_properties(_core PROPERTIES
  INSTALL_RPATH "$ORIGIN/../../cmeel.prefix/lib"
  BUILD_WITH_INSTALL_RPATH ON)
install(TARGETS _core LIBRARY DESTINATION coopctl/model)
