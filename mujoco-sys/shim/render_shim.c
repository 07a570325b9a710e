/* olx render shim: windowless OpenGL contexts (EGL device / surfaceless, OSMesa) and MuJoCo
 * rendering calls guarded against mju_error.
 *
 * Why C: MuJoCo reports errors through mju_error, which exits the process unless a handler
 * longjmps out of it; Rust cannot call setjmp soundly, so the guard (shim.h) lives in C.
 *
 * GL libraries are opened with dlopen at run time, so nothing links -lEGL or -lOSMesa and no
 * EGL/OSMesa headers are needed to build: the few Khronos constants used are spelled out below.
 * MuJoCo's glad loader looks for eglGetProcAddress, then OSMesaGetProcAddress, in the global
 * symbol table the first time mjr_makeContext runs, and caches the outcome for the process.
 * A library is therefore first opened RTLD_LOCAL to try it, and promoted to RTLD_GLOBAL only
 * after a context was created and made current. */
#include "render_shim.h"
#include "shim.h"

#include <dlfcn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---------------------------------------------------------------------------------------------
 * Messages */

static void olx_msg(char* msg, int msg_len, const char* fmt, ...) {
  if (!msg || msg_len <= 0) return;
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, (size_t)msg_len, fmt, ap);
  va_end(ap);
}

/* ---------------------------------------------------------------------------------------------
 * Khronos constants (values from EGL/egl.h, EGL/eglext.h, GL/osmesa.h, GL/gl.h). */

typedef void* EGLDisplay;
typedef void* EGLConfig;
typedef void* EGLContext;
typedef void* EGLSurface;
typedef void* EGLDeviceEXT;
typedef int32_t EGLint;
typedef unsigned int EGLBoolean;
typedef unsigned int EGLenum;

#define OLX_EGL_ALPHA_SIZE 0x3021
#define OLX_EGL_BLUE_SIZE 0x3022
#define OLX_EGL_GREEN_SIZE 0x3023
#define OLX_EGL_RED_SIZE 0x3024
#define OLX_EGL_DEPTH_SIZE 0x3025
#define OLX_EGL_STENCIL_SIZE 0x3026
#define OLX_EGL_SURFACE_TYPE 0x3033
#define OLX_EGL_NONE 0x3038
#define OLX_EGL_RENDERABLE_TYPE 0x3040
#define OLX_EGL_VENDOR 0x3053
#define OLX_EGL_EXTENSIONS 0x3055
#define OLX_EGL_OPENGL_API 0x30A2
#define OLX_EGL_OPENGL_BIT 0x0008
#define OLX_EGL_PBUFFER_BIT 0x0001
#define OLX_EGL_PLATFORM_DEVICE_EXT 0x313F
#define OLX_EGL_PLATFORM_SURFACELESS_MESA 0x31DD
#define OLX_EGL_DRM_DEVICE_FILE_EXT 0x3233

#define OLX_GL_VENDOR 0x1F00
#define OLX_GL_RENDERER 0x1F01
#define OLX_GL_VERSION 0x1F02
#define OLX_GL_RGBA 0x1908
#define OLX_GL_UNSIGNED_BYTE 0x1401

#define OLX_OSMESA_FORMAT 0x22
#define OLX_OSMESA_DEPTH_BITS 0x30
#define OLX_OSMESA_STENCIL_BITS 0x31
#define OLX_OSMESA_ACCUM_BITS 0x32
#define OLX_OSMESA_PROFILE 0x33
#define OLX_OSMESA_COMPAT_PROFILE 0x35

typedef void (*olx_fnptr)(void);
typedef olx_fnptr (*PFN_eglGetProcAddress)(const char*);
typedef EGLint (*PFN_eglGetError)(void);
typedef EGLDisplay (*PFN_eglGetPlatformDisplayEXT)(EGLenum, void*, const EGLint*);
typedef EGLBoolean (*PFN_eglInitialize)(EGLDisplay, EGLint*, EGLint*);
typedef EGLBoolean (*PFN_eglTerminate)(EGLDisplay);
typedef const char* (*PFN_eglQueryString)(EGLDisplay, EGLint);
typedef EGLBoolean (*PFN_eglChooseConfig)(EGLDisplay, const EGLint*, EGLConfig*, EGLint,
                                          EGLint*);
typedef EGLBoolean (*PFN_eglBindAPI)(EGLenum);
typedef EGLContext (*PFN_eglCreateContext)(EGLDisplay, EGLConfig, EGLContext, const EGLint*);
typedef EGLBoolean (*PFN_eglDestroyContext)(EGLDisplay, EGLContext);
typedef EGLBoolean (*PFN_eglMakeCurrent)(EGLDisplay, EGLSurface, EGLSurface, EGLContext);
typedef EGLContext (*PFN_eglGetCurrentContext)(void);
typedef EGLBoolean (*PFN_eglQueryDevicesEXT)(EGLint, EGLDeviceEXT*, EGLint*);
typedef const char* (*PFN_eglQueryDeviceStringEXT)(EGLDeviceEXT, EGLint);

typedef void* OSMesaContext;
typedef OSMesaContext (*PFN_OSMesaCreateContextAttribs)(const int*, OSMesaContext);
typedef OSMesaContext (*PFN_OSMesaCreateContextExt)(unsigned int, int, int, int, OSMesaContext);
typedef unsigned char (*PFN_OSMesaMakeCurrent)(OSMesaContext, void*, unsigned int, int, int);
typedef void (*PFN_OSMesaDestroyContext)(OSMesaContext);
typedef OSMesaContext (*PFN_OSMesaGetCurrentContext)(void);
typedef olx_fnptr (*PFN_OSMesaGetProcAddress)(const char*);

typedef const unsigned char* (*PFN_glGetString)(unsigned int);

/* ---------------------------------------------------------------------------------------------
 * Context object */

struct olx_shim_gl {
  int backend;
  void* lib; /* dlopen handle, kept open for the life of the process (see destroy) */
  char platform[160];
  char renderer[160];
  char version[160];
  /* EGL */
  EGLDisplay dpy;
  EGLContext ctx;
  PFN_eglMakeCurrent egl_make_current;
  PFN_eglDestroyContext egl_destroy_context;
  PFN_eglTerminate egl_terminate;
  PFN_eglGetError egl_get_error;
  PFN_eglGetCurrentContext egl_get_current_context;
  /* OSMesa */
  OSMesaContext osm;
  void* osm_buffer;
  int osm_width, osm_height;
  PFN_OSMesaMakeCurrent osm_make_current;
  PFN_OSMesaDestroyContext osm_destroy;
  PFN_OSMesaGetCurrentContext osm_get_current;
};

static void* olx_dlopen_local(const char* const* names, const char** opened, char* msg,
                              int msg_len) {
  const char* last = "";
  for (int i = 0; names[i]; i++) {
    void* h = dlopen(names[i], RTLD_NOW | RTLD_LOCAL);
    if (h) {
      *opened = names[i];
      return h;
    }
    last = dlerror();
  }
  olx_msg(msg, msg_len, "cannot load %s (%s)", names[0], last ? last : "unknown dlopen error");
  return NULL;
}

/* Re-opens an already loaded library with RTLD_GLOBAL so MuJoCo's glad finds it. */
static int olx_promote_global(const char* name, char* msg, int msg_len) {
  void* h = dlopen(name, RTLD_NOW | RTLD_NOLOAD | RTLD_GLOBAL);
  if (!h) {
    const char* e = dlerror();
    olx_msg(msg, msg_len, "cannot make %s global (%s)", name, e ? e : "unknown dlopen error");
    return 1;
  }
  /* Drop the extra reference; the library stays loaded through gl->lib. */
  dlclose(h);
  return 0;
}

static void olx_fill_strings(olx_shim_gl* gl, olx_fnptr (*getproc)(const char*)) {
  gl->renderer[0] = '\0';
  gl->version[0] = '\0';
  PFN_glGetString get_string = (PFN_glGetString)getproc("glGetString");
  if (!get_string) return;
  const unsigned char* r = get_string(OLX_GL_RENDERER);
  const unsigned char* v = get_string(OLX_GL_VERSION);
  snprintf(gl->renderer, sizeof gl->renderer, "%s", r ? (const char*)r : "");
  snprintf(gl->version, sizeof gl->version, "%s", v ? (const char*)v : "");
}

/* ---------------------------------------------------------------------------------------------
 * EGL */

typedef struct {
  PFN_eglGetProcAddress get_proc;
  PFN_eglGetError get_error;
  PFN_eglInitialize initialize;
  PFN_eglTerminate terminate;
  PFN_eglQueryString query_string;
  PFN_eglChooseConfig choose_config;
  PFN_eglBindAPI bind_api;
  PFN_eglCreateContext create_context;
  PFN_eglDestroyContext destroy_context;
  PFN_eglMakeCurrent make_current;
  PFN_eglGetCurrentContext get_current_context;
  PFN_eglGetPlatformDisplayEXT get_platform_display;
  PFN_eglQueryDevicesEXT query_devices;
  PFN_eglQueryDeviceStringEXT query_device_string;
} olx_egl_fns;

static olx_egl_fns olx_egl;

static olx_egl_fns olx_egl_load(void* lib) {
  olx_egl_fns f;
  memset(&f, 0, sizeof f);
  f.get_proc = (PFN_eglGetProcAddress)dlsym(lib, "eglGetProcAddress");
  f.get_error = (PFN_eglGetError)dlsym(lib, "eglGetError");
  f.initialize = (PFN_eglInitialize)dlsym(lib, "eglInitialize");
  f.terminate = (PFN_eglTerminate)dlsym(lib, "eglTerminate");
  f.query_string = (PFN_eglQueryString)dlsym(lib, "eglQueryString");
  f.choose_config = (PFN_eglChooseConfig)dlsym(lib, "eglChooseConfig");
  f.bind_api = (PFN_eglBindAPI)dlsym(lib, "eglBindAPI");
  f.create_context = (PFN_eglCreateContext)dlsym(lib, "eglCreateContext");
  f.destroy_context = (PFN_eglDestroyContext)dlsym(lib, "eglDestroyContext");
  f.make_current = (PFN_eglMakeCurrent)dlsym(lib, "eglMakeCurrent");
  f.get_current_context = (PFN_eglGetCurrentContext)dlsym(lib, "eglGetCurrentContext");
  if (f.get_proc) {
    f.get_platform_display =
        (PFN_eglGetPlatformDisplayEXT)f.get_proc("eglGetPlatformDisplayEXT");
    f.query_devices = (PFN_eglQueryDevicesEXT)f.get_proc("eglQueryDevicesEXT");
    f.query_device_string = (PFN_eglQueryDeviceStringEXT)f.get_proc("eglQueryDeviceStringEXT");
  }
  return f;
}

/* Tries one display: initialize, choose a pbuffer-capable OpenGL config, create a
 * compatibility context and make it current without a surface. Returns 0 on success.
 * Displays are never terminated: EGL hands out one display per platform/device and process, so
 * terminating it would break every other context on it. */
static int olx_egl_try_display(olx_shim_gl* gl, EGLDisplay dpy, const char* what, char* why,
                               int why_len) {
  if (!dpy) {
    olx_msg(why, why_len, "%s: no display (EGL error 0x%x)", what, olx_egl.get_error());
    return 1;
  }
  EGLint major = 0, minor = 0;
  if (!olx_egl.initialize(dpy, &major, &minor)) {
    olx_msg(why, why_len, "%s: eglInitialize failed (EGL error 0x%x)", what,
            olx_egl.get_error());
    return 1;
  }
  /* EGL_SURFACE_TYPE must be given: the default (window) yields no config on surfaceless. */
  const EGLint attribs[] = {OLX_EGL_RED_SIZE,        8,
                            OLX_EGL_GREEN_SIZE,      8,
                            OLX_EGL_BLUE_SIZE,       8,
                            OLX_EGL_ALPHA_SIZE,      8,
                            OLX_EGL_DEPTH_SIZE,      24,
                            OLX_EGL_STENCIL_SIZE,    8,
                            OLX_EGL_RENDERABLE_TYPE, OLX_EGL_OPENGL_BIT,
                            OLX_EGL_SURFACE_TYPE,    OLX_EGL_PBUFFER_BIT,
                            OLX_EGL_NONE};
  EGLConfig cfg = NULL;
  EGLint n = 0;
  if (!olx_egl.choose_config(dpy, attribs, &cfg, 1, &n) || n < 1) {
    olx_msg(why, why_len, "%s: no RGBA8/depth24/stencil8 OpenGL pbuffer config (EGL error 0x%x)",
            what, olx_egl.get_error());
    return 1;
  }
  if (!olx_egl.bind_api(OLX_EGL_OPENGL_API)) {
    olx_msg(why, why_len, "%s: eglBindAPI(EGL_OPENGL_API) failed (EGL error 0x%x)", what,
            olx_egl.get_error());
    return 1;
  }
  /* No attributes: a compatibility-profile context, which MuJoCo's fixed-function code needs. */
  EGLContext ctx = olx_egl.create_context(dpy, cfg, NULL, NULL);
  if (!ctx) {
    olx_msg(why, why_len, "%s: eglCreateContext failed (EGL error 0x%x)", what,
            olx_egl.get_error());
    return 1;
  }
  if (!olx_egl.make_current(dpy, NULL, NULL, ctx)) {
    olx_msg(why, why_len, "%s: eglMakeCurrent without surface failed (EGL error 0x%x)", what,
            olx_egl.get_error());
    olx_egl.destroy_context(dpy, ctx);
    return 1;
  }
  const char* vendor = olx_egl.query_string(dpy, OLX_EGL_VENDOR);
  snprintf(gl->platform, sizeof gl->platform, "EGL %d.%d %s (%s)", (int)major, (int)minor, what,
           vendor ? vendor : "unknown vendor");
  gl->dpy = dpy;
  gl->ctx = ctx;
  return 0;
}

static int olx_egl_device_is_software(EGLDeviceEXT dev) {
  if (!olx_egl.query_device_string) return 0;
  const char* ext = olx_egl.query_device_string(dev, OLX_EGL_EXTENSIONS);
  return ext && strstr(ext, "EGL_MESA_device_software") != NULL;
}

static int olx_egl_create(olx_shim_gl* gl, char* msg, int msg_len) {
  static const char* const names[] = {"libEGL.so.1", "libEGL.so", NULL};
  const char* opened = NULL;
  void* lib = olx_dlopen_local(names, &opened, msg, msg_len);
  if (!lib) return 1;
  olx_egl = olx_egl_load(lib);
  if (!olx_egl.get_proc || !olx_egl.get_error || !olx_egl.initialize || !olx_egl.terminate ||
      !olx_egl.query_string || !olx_egl.choose_config || !olx_egl.bind_api ||
      !olx_egl.create_context || !olx_egl.destroy_context || !olx_egl.make_current ||
      !olx_egl.get_current_context) {
    olx_msg(msg, msg_len, "%s lacks core EGL 1.4 entry points", opened);
    dlclose(lib);
    return 1;
  }
  if (!olx_egl.get_platform_display) {
    olx_msg(msg, msg_len, "%s has no eglGetPlatformDisplayEXT (EGL_EXT_platform_base)", opened);
    dlclose(lib);
    return 1;
  }

  /* Order: hardware EGL devices (NVIDIA on a GPU machine), then Mesa surfaceless (llvmpipe on
   * CPU), then software devices. */
  char why[3][256] = {{0}, {0}, {0}};
  enum { MAXDEV = 16 };
  EGLDeviceEXT devs[MAXDEV];
  EGLint ndev = 0;
  if (olx_egl.query_devices && !olx_egl.query_devices(MAXDEV, devs, &ndev)) ndev = 0;
  int done = 0;
  for (int pass = 0; pass < 3 && !done; pass++) {
    if (pass == 1) {
      EGLDisplay dpy =
          olx_egl.get_platform_display(OLX_EGL_PLATFORM_SURFACELESS_MESA, NULL, NULL);
      done = olx_egl_try_display(gl, dpy, "surfaceless", why[1], sizeof why[1]) == 0;
      continue;
    }
    for (EGLint i = 0; i < ndev && !done; i++) {
      int software = olx_egl_device_is_software(devs[i]);
      if ((pass == 0) == software) continue;
      const char* file = olx_egl.query_device_string
                             ? olx_egl.query_device_string(devs[i], OLX_EGL_DRM_DEVICE_FILE_EXT)
                             : NULL;
      char what[96];
      snprintf(what, sizeof what, "device %d%s%s%s", (int)i, software ? " software" : "",
               file ? " " : "", file ? file : "");
      EGLDisplay dpy = olx_egl.get_platform_display(OLX_EGL_PLATFORM_DEVICE_EXT, devs[i], NULL);
      done = olx_egl_try_display(gl, dpy, what, why[pass], sizeof why[pass]) == 0;
    }
  }
  if (!done) {
    olx_msg(msg, msg_len,
            "no EGL display gave an OpenGL context (%d device(s)); hardware: %s; surfaceless: %s; "
            "software: %s. On Debian install libegl1 libegl-mesa0 libgl1-mesa-dri",
            (int)ndev, why[0][0] ? why[0] : "none tried", why[1][0] ? why[1] : "none tried",
            why[2][0] ? why[2] : "none tried");
    dlclose(lib);
    return 1;
  }
  if (olx_promote_global(opened, msg, msg_len)) {
    olx_egl.make_current(gl->dpy, NULL, NULL, NULL);
    olx_egl.destroy_context(gl->dpy, gl->ctx);
    dlclose(lib);
    return 1;
  }
  gl->lib = lib;
  gl->egl_make_current = olx_egl.make_current;
  gl->egl_destroy_context = olx_egl.destroy_context;
  gl->egl_terminate = olx_egl.terminate;
  gl->egl_get_error = olx_egl.get_error;
  gl->egl_get_current_context = olx_egl.get_current_context;
  olx_fill_strings(gl, olx_egl.get_proc);
  return 0;
}

/* ---------------------------------------------------------------------------------------------
 * OSMesa */

static int olx_osmesa_create(olx_shim_gl* gl, int width, int height, char* msg, int msg_len) {
  static const char* const names[] = {"libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so", NULL};
  const char* opened = NULL;
  void* lib = olx_dlopen_local(names, &opened, msg, msg_len);
  if (!lib) {
    size_t n = strlen(msg);
    if ((int)n < msg_len)
      olx_msg(msg + n, msg_len - (int)n, ". On Debian install libosmesa6");
    return 1;
  }
  PFN_OSMesaCreateContextAttribs create_attribs =
      (PFN_OSMesaCreateContextAttribs)dlsym(lib, "OSMesaCreateContextAttribs");
  PFN_OSMesaCreateContextExt create_ext =
      (PFN_OSMesaCreateContextExt)dlsym(lib, "OSMesaCreateContextExt");
  PFN_OSMesaMakeCurrent make_current = (PFN_OSMesaMakeCurrent)dlsym(lib, "OSMesaMakeCurrent");
  PFN_OSMesaDestroyContext destroy = (PFN_OSMesaDestroyContext)dlsym(lib, "OSMesaDestroyContext");
  PFN_OSMesaGetCurrentContext get_current =
      (PFN_OSMesaGetCurrentContext)dlsym(lib, "OSMesaGetCurrentContext");
  PFN_OSMesaGetProcAddress get_proc =
      (PFN_OSMesaGetProcAddress)dlsym(lib, "OSMesaGetProcAddress");
  if ((!create_attribs && !create_ext) || !make_current || !destroy || !get_current ||
      !get_proc) {
    olx_msg(msg, msg_len, "%s lacks OSMesa entry points", opened);
    dlclose(lib);
    return 1;
  }
  OSMesaContext ctx = NULL;
  if (create_attribs) {
    const int attribs[] = {OLX_OSMESA_FORMAT,     OLX_GL_RGBA, OLX_OSMESA_DEPTH_BITS,
                           24,                    OLX_OSMESA_STENCIL_BITS, 8,
                           OLX_OSMESA_ACCUM_BITS, 0,           OLX_OSMESA_PROFILE,
                           OLX_OSMESA_COMPAT_PROFILE, 0};
    ctx = create_attribs(attribs, NULL);
  }
  if (!ctx && create_ext) ctx = create_ext(OLX_GL_RGBA, 24, 8, 0, NULL);
  if (!ctx) {
    olx_msg(msg, msg_len, "%s: OSMesaCreateContext (RGBA, depth 24, stencil 8) failed", opened);
    dlclose(lib);
    return 1;
  }
  /* MuJoCo renders into its own framebuffer object; this buffer only backs the default one. */
  void* buffer = calloc((size_t)width * (size_t)height, 4);
  if (!buffer) {
    olx_msg(msg, msg_len, "cannot allocate a %dx%d OSMesa buffer", width, height);
    destroy(ctx);
    dlclose(lib);
    return 1;
  }
  if (!make_current(ctx, buffer, OLX_GL_UNSIGNED_BYTE, width, height)) {
    olx_msg(msg, msg_len, "%s: OSMesaMakeCurrent (%dx%d) failed", opened, width, height);
    free(buffer);
    destroy(ctx);
    dlclose(lib);
    return 1;
  }
  if (olx_promote_global(opened, msg, msg_len)) {
    destroy(ctx);
    free(buffer);
    dlclose(lib);
    return 1;
  }
  gl->lib = lib;
  gl->osm = ctx;
  gl->osm_buffer = buffer;
  gl->osm_width = width;
  gl->osm_height = height;
  gl->osm_make_current = make_current;
  gl->osm_destroy = destroy;
  gl->osm_get_current = get_current;
  snprintf(gl->platform, sizeof gl->platform, "OSMesa (%s)", opened);
  olx_fill_strings(gl, get_proc);
  return 0;
}

/* ---------------------------------------------------------------------------------------------
 * Public context API */

olx_shim_gl* olx_shim_gl_create(int backend, int width, int height, char* msg, int msg_len) {
  if (width <= 0 || height <= 0) {
    olx_msg(msg, msg_len, "invalid buffer size %dx%d", width, height);
    return NULL;
  }
  olx_shim_gl* gl = (olx_shim_gl*)calloc(1, sizeof *gl);
  if (!gl) {
    olx_msg(msg, msg_len, "out of memory");
    return NULL;
  }
  gl->backend = backend;
  int rc;
  if (backend == OLX_SHIM_GL_EGL) {
    rc = olx_egl_create(gl, msg, msg_len);
  } else if (backend == OLX_SHIM_GL_OSMESA) {
    rc = olx_osmesa_create(gl, width, height, msg, msg_len);
  } else {
    olx_msg(msg, msg_len, "unknown backend code %d", backend);
    rc = 1;
  }
  if (rc) {
    free(gl);
    return NULL;
  }
  return gl;
}

int olx_shim_gl_make_current(olx_shim_gl* gl, char* msg, int msg_len) {
  if (!gl) {
    olx_msg(msg, msg_len, "null GL context");
    return 1;
  }
  if (gl->backend == OLX_SHIM_GL_EGL) {
    if (gl->egl_get_current_context() == gl->ctx) return 0;
    if (!gl->egl_make_current(gl->dpy, NULL, NULL, gl->ctx)) {
      olx_msg(msg, msg_len, "eglMakeCurrent failed (EGL error 0x%x)", gl->egl_get_error());
      return 1;
    }
    return 0;
  }
  if (gl->osm_get_current() == gl->osm) return 0;
  if (!gl->osm_make_current(gl->osm, gl->osm_buffer, OLX_GL_UNSIGNED_BYTE, gl->osm_width,
                            gl->osm_height)) {
    olx_msg(msg, msg_len, "OSMesaMakeCurrent failed");
    return 1;
  }
  return 0;
}

void olx_shim_gl_destroy(olx_shim_gl* gl) {
  if (!gl) return;
  if (gl->backend == OLX_SHIM_GL_EGL) {
    if (gl->egl_get_current_context() == gl->ctx) gl->egl_make_current(gl->dpy, NULL, NULL, NULL);
    gl->egl_destroy_context(gl->dpy, gl->ctx);
    /* No eglTerminate: the display is shared by every context on it in this process, and
     * terminating it would invalidate other live renderers. */
  } else {
    gl->osm_destroy(gl->osm);
    free(gl->osm_buffer);
  }
  /* The library handle is deliberately not closed: MuJoCo's glad keeps function pointers into
   * it for the rest of the process. */
  free(gl);
}

const char* olx_shim_gl_platform(const olx_shim_gl* gl) { return gl ? gl->platform : ""; }
const char* olx_shim_gl_renderer(const olx_shim_gl* gl) { return gl ? gl->renderer : ""; }
const char* olx_shim_gl_version(const olx_shim_gl* gl) { return gl ? gl->version : ""; }

/* ---------------------------------------------------------------------------------------------
 * Guarded MuJoCo calls (mj's guard from shim.h: thread-local error hook + setjmp/longjmp).
 * Each returns OLX_SHIM_* status flags: bit 0 = mju_error fired (message in msg), bit 1 = a
 * MuJoCo warning is waiting in this thread's warning list. */

int olx_shim_mjv_make_scene(const mjModel* m, mjvScene* scn, int maxgeom, char* msg,
                            int msg_len) {
  OLX_SHIM_GUARDED(msg, msg_len, mjv_makeScene(m, scn, maxgeom));
}

static void olx_make_context_raw(const mjModel* m, mjrContext* con, int fontscale) {
  mjr_makeContext(m, con, fontscale);
  mjr_setBuffer(mjFB_OFFSCREEN, con);
}

static int olx_make_context_guarded(const mjModel* m, mjrContext* con, int fontscale, char* msg,
                                    int msg_len) {
  OLX_SHIM_GUARDED(msg, msg_len, olx_make_context_raw(m, con, fontscale));
}

int olx_shim_mjr_make_context(const mjModel* m, mjrContext* con, int fontscale, int offsamples,
                              char* msg, int msg_len) {
  mjModel* shallow = NULL;
  const mjModel* use = m;
  if (offsamples >= 0 && offsamples != m->vis.quality.offsamples) {
    /* mjr_makeContext only reads the model; a shallow copy of the struct (array pointers
     * shared) with another offsamples changes the multisample buffer without touching the
     * shared, read-only model. Heap: mjModel is large. */
    shallow = (mjModel*)malloc(sizeof *shallow);
    if (!shallow) {
      olx_msg(msg, msg_len, "mjr_makeContext: out of memory");
      return OLX_SHIM_ERROR;
    }
    memcpy(shallow, m, sizeof *shallow);
    shallow->vis.quality.offsamples = offsamples;
    use = shallow;
  }
  int rc = olx_make_context_guarded(use, con, fontscale, msg, msg_len);
  free(shallow);
  if (!(rc & OLX_SHIM_ERROR) && con->currentBuffer != mjFB_OFFSCREEN) {
    olx_msg(msg, msg_len, "mjr_setBuffer: the offscreen framebuffer could not be selected");
    rc |= OLX_SHIM_ERROR;
  }
  return rc;
}

static void olx_render_frame_raw(const mjModel* m, mjData* d, const mjvOption* opt,
                                 mjvCamera* cam, mjvScene* scn, mjrContext* con, mjrRect vp,
                                 unsigned char* rgb, float* depth) {
  mjr_setBuffer(mjFB_OFFSCREEN, con);
  mjv_updateScene(m, d, opt, NULL, cam, mjCAT_ALL, scn);
  mjr_render(vp, scn, con);
  mjr_readPixels(rgb, depth, vp, con);
}

int olx_shim_render_frame(const mjModel* m, mjData* d, const mjvOption* opt, mjvCamera* cam,
                          mjvScene* scn, mjrContext* con, int width, int height,
                          unsigned char* rgb, float* depth, char* msg, int msg_len) {
  mjrRect vp = {0, 0, width, height};
  OLX_SHIM_GUARDED(msg, msg_len,
                   olx_render_frame_raw(m, d, opt, cam, scn, con, vp, rgb, depth));
}
