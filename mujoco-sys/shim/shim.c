/* Placeholder; the guarded entry points are added with the safe wrapper. */
#include "shim.h"
