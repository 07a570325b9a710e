#include <mujoco/mujoco.h>
#include "shim/shim.h"
