/* Guarded rendering entry points and GL context creation (added with olx-core's render module). */
#include "shim.h"
