/* olx error shim: recoverable MuJoCo errors (see shim.c). */
#ifndef OLX_SHIM_H
#define OLX_SHIM_H
#include <mujoco/mujoco.h>

/* Length of the buffer that receives MuJoCo's error message. */
#define OLX_SHIM_MSG_LEN 1024

#endif
