/* Trigger input debouncing with timestamps.
 *
 * The first change of level after a quiet period is reported at once, stamped with the time
 * the change was captured (the pin-change interrupt's timestamp), and the input is then
 * locked for debounce_us: bounces inside the lock are ignored. When the lock ends with the
 * input at a different level than last reported (a real second edge, or a glitch that went
 * back), the next sample reports that edge. Times are MCU microseconds (wrapping). */
#ifndef FP_DEBOUNCE_H
#define FP_DEBOUNCE_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint8_t level;   /* last reported level */
    uint8_t locked;
    uint32_t lock_start_us;
    uint16_t count;  /* edges reported (wrapping) */
} fp_debounce;

void fp_debounce_init(fp_debounce *d, uint8_t level);
/* A sample: the input's level, the time it last changed (or now), and now. Returns
 * FP_EDGE_NONE, FP_EDGE_RISING or FP_EDGE_FALLING; on an edge *t_us is its time. */
uint8_t fp_debounce_update(fp_debounce *d, uint8_t level, uint32_t changed_us, uint32_t now_us,
                           uint32_t debounce_us, uint32_t *t_us);

#ifdef __cplusplus
}
#endif

#endif
