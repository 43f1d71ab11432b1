/* Canonical one-line text of a message, the same as firmware_protocol.canonical() in Python.
 * Host tools and tests only (uses snprintf). */
#ifndef FP_FORMAT_H
#define FP_FORMAT_H

#include <stddef.h>

#include "fp_proto.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Writes e.g. "set_channels seq=1 us=1500,1600"; returns the length, or -1 if cap is too small. */
int fp_format(const fp_msg *m, char *buf, size_t cap);

#ifdef __cplusplus
}
#endif

#endif
