/* olx render shim: OpenGL context creation for offscreen rendering and MuJoCo rendering calls
 * guarded against mju_error (see render_shim.c).
 *
 * Context creation and destruction are not thread-safe: callers serialize them (olx-core holds
 * a process-wide lock). A context is used only on the thread that created it.
 *
 * The olx_shim_gl_* functions return 0 (or non-NULL) on success; on failure they write a
 * NUL-terminated message of at most `msg_len - 1` bytes into `msg`. The guarded mjv_/mjr_
 * wrappers return the OLX_SHIM_* status flags of shim.h (bit 0: mju_error fired, message in
 * `msg`; bit 1: a MuJoCo warning waits in this thread's warning list). */
#ifndef OLX_RENDER_SHIM_H
#define OLX_RENDER_SHIM_H
#include <mujoco/mujoco.h>

/* Backend codes for olx_shim_gl_create. */
#define OLX_SHIM_GL_EGL 1
#define OLX_SHIM_GL_OSMESA 2

/* An offscreen OpenGL context (EGL or OSMesa) owned by the shim. Opaque. */
typedef struct olx_shim_gl olx_shim_gl;

/* Loads the platform library of `backend` (libEGL.so.1 or libOSMesa.so.8/.6) at run time,
 * creates an OpenGL compatibility context with no window and makes it current on the calling
 * thread. The library becomes visible in the global symbol table (RTLD_GLOBAL) only once a
 * context was created, so a failed EGL attempt never shadows a later OSMesa one for MuJoCo's
 * GL loader. `width` x `height` sizes the OSMesa colour buffer (EGL needs none).
 * Returns NULL on failure, with the reason in `msg`. */
olx_shim_gl* olx_shim_gl_create(int backend, int width, int height, char* msg, int msg_len);

/* Makes `gl` current on the calling thread. Returns 0 on success. */
int olx_shim_gl_make_current(olx_shim_gl* gl, char* msg, int msg_len);

/* Releases the context if it is current, destroys it and frees `gl`. NULL is ignored. */
void olx_shim_gl_destroy(olx_shim_gl* gl);

/* A static description of the context, e.g. "EGL surfaceless (Mesa Project)". */
const char* olx_shim_gl_platform(const olx_shim_gl* gl);

/* GL_RENDERER / GL_VERSION strings of the current context ("" when unavailable). */
const char* olx_shim_gl_renderer(const olx_shim_gl* gl);
const char* olx_shim_gl_version(const olx_shim_gl* gl);

/* mjv_makeScene guarded against mju_error. */
int olx_shim_mjv_make_scene(const mjModel* m, mjvScene* scn, int maxgeom, char* msg, int msg_len);

/* mjr_makeContext followed by mjr_setBuffer(mjFB_OFFSCREEN), guarded against mju_error.
 * `offsamples` < 0 keeps the model's <quality offsamples>; otherwise it overrides it (0 turns
 * multisampling off) without modifying the model. Fails when the offscreen buffer cannot be
 * selected. The caller's GL context must be current. */
int olx_shim_mjr_make_context(const mjModel* m, mjrContext* con, int fontscale, int offsamples,
                              char* msg, int msg_len);

/* One frame: mjv_updateScene(all categories) + mjr_render + mjr_readPixels into `rgb`
 * (width*height*3 bytes, may be NULL) and `depth` (width*height floats, may be NULL), with
 * the viewport (0, 0, width, height). Rows are bottom-up as OpenGL returns them. Guarded
 * against mju_error. The caller's GL context must be current. */
int olx_shim_render_frame(const mjModel* m, mjData* d, const mjvOption* opt, mjvCamera* cam,
                          mjvScene* scn, mjrContext* con, int width, int height,
                          unsigned char* rgb, float* depth, char* msg, int msg_len);

#endif
