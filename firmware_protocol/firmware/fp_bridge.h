/* The bridge core: host link, channel values with failsafe, holder output, trigger inputs.
 *
 * The main loop feeds received bytes to fp_bridge_rx() and calls fp_bridge_poll() often
 * (every 100 us or so); the PPM timer ISR calls fp_ppm_next(&bridge.ppm, ...). No valid
 * SetChannels for failsafe_us (and at power-up, before the first) puts the channels at their
 * failsafe values; the next valid SetChannels ends the failsafe. Each change of the failsafe
 * state sends an unsolicited Status (token 0). */
#ifndef FP_BRIDGE_H
#define FP_BRIDGE_H

#include <stdint.h>

#include "fp_debounce.h"
#include "fp_ppm.h"
#include "fp_proto.h"

#ifdef __cplusplus
extern "C" {
#endif

#define FP_FW_MAJOR 1
#define FP_FW_MINOR 0
#define FP_FW_PATCH 0
#define FP_MAX_INPUTS 8
#define FP_DEFAULT_FAILSAFE_MS 250
#define FP_DEFAULT_DEBOUNCE_US 5000
#define FP_FAILSAFE_MS_MIN 20
#define FP_FAILSAFE_MS_MAX 10000
#define FP_DEBOUNCE_US_MAX 50000

typedef struct {
    fp_rx rx;
    fp_ppm_sched ppm;
    uint8_t inputs;
    uint16_t channels[FP_MAX_CHANNELS];    /* last commanded */
    uint16_t failsafe_us[FP_MAX_CHANNELS];
    uint32_t failsafe_timeout_us;
    uint32_t debounce_us;
    uint32_t last_frame_us;
    uint8_t failsafe;
    uint8_t flags; /* FP_FLAG_CONFIGURED, FP_FLAG_CHANNELS_SEEN */
    uint16_t last_seq;
    uint16_t frame_errors;
    uint8_t holder_level, holder_pulsing;
    uint32_t holder_end_us;
    fp_debounce input[FP_MAX_INPUTS];
} fp_bridge;

/* ppm->channels is the channel count; inputs 0..FP_MAX_INPUTS. Drives the failsafe values. */
int fp_bridge_init(fp_bridge *b, const fp_ppm_cfg *ppm, uint8_t inputs);
void fp_bridge_rx(fp_bridge *b, uint8_t byte);
void fp_bridge_poll(fp_bridge *b);
/* The status flags now (FP_FLAG_*). */
uint8_t fp_bridge_flags(const fp_bridge *b);

#ifdef __cplusplus
}
#endif

#endif
