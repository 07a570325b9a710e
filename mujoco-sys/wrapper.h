#include <mujoco/mujoco.h>
#include "shim/shim.h"
#include "shim/render_shim.h"
